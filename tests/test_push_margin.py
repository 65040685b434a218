"""The recovering controllers keep a margin on the full robot.

Issue acceptance: they also recover from pushes 25 % larger than the scenario's, at
other moments of single support. Each push scenario's force is scaled by 1.25 and
applied early (0.25 s) and late (0.65 s) into the 0.8 s single support of the second
step instead of at its middle.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = [
    (f"push_{d}_{k}", moment)
    for d in ("forward", "backward", "lateral_out", "lateral_in")
    for k in ("end_of_step", "tracking")
    for moment in (1.45, 1.85)
]


def _run(name: str, start: float) -> tuple[bool, float | None, str | None, float, dict]:
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.results import summarize
    from biped_dcm.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    (p,) = sc.pushes
    bigger = dataclasses.replace(p, start=start, force=(1.25 * p.force[0], 1.25 * p.force[1]))
    sc = dataclasses.replace(sc, pushes=(bigger,))
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    return log.fell, log.fall_time, log.fall_reason, bigger.impulse, summarize(log)["pushes"][0]


@pytest.fixture(scope="module")
def margin_runs() -> dict:
    """All margin runs, two at a time."""
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = {case: pool.submit(_run, *case) for case in CASES}
        return {case: f.result() for case, f in futures.items()}


@pytest.mark.parametrize("case", CASES, ids=[f"{n}@{t}" for n, t in CASES])
def test_recovers_from_a_25_percent_larger_push_elsewhere_in_single_support(margin_runs, case):
    """A 25 % larger push, early or late in single support, is still recovered: no fall,
    and physically (the DCM back on the plan with the feet holding, ``recovered_at``)."""
    fell, fall_time, reason, impulse, push = margin_runs[case]
    assert not fell, f"{case}: {impulse} N s fell at {fall_time} s: {reason}"
    assert push["recovered_at"] is not None, f"{case}: {push['recovery_violation']}"


def test_push_margin_script_prints_the_point_mass_margin():
    """``scripts/push_margin.py`` on the point mass alone (a coarse bracket): it runs and
    prints a survived impulse and the next one tried, which was not survived."""
    import re
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "push_margin.py"), "--backends", "lip",
         "--controllers", "tracking", "--directions", "forward", "--tolerance", "2", "--jobs", "1"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stdout.splitlines() if line.startswith("tracking"))
    lo, hi = map(float, re.findall(r"\d+\.\d+", row)[:2])
    assert 0 < lo < hi <= lo + 2.0 and "dcm_diverged" in row, row


def test_push_margin_set_changes_a_scenario_key_and_names_a_bad_one():
    """``--set TABLE.KEY=VALUE``: a valid setting runs (the point mass with stepping and
    the short double support); a value the scenario rejects, or a malformed setting,
    exits 2 with a message naming the key and the value, no traceback."""
    import subprocess
    import sys

    script = [sys.executable, str(ROOT / "scripts" / "push_margin.py")]
    proc = subprocess.run(
        [*script, "--backends", "lip", "--controllers", "tracking", "--directions", "forward",
         "--stepping", "on", "--tolerance", "4", "--jobs", "1",
         "--set", "stepping.double_support_min=0.05"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert any(line.startswith("tracking") for line in proc.stdout.splitlines())
    for setting, named in [
        ("stepping.double_support_min=-0.1", ["stepping.double_support_min", "-0.1"]),
        ("stepping.double_support_min=short", ["stepping.double_support_min", "short"]),
        ("double_support_min", ["double_support_min", "TABLE.KEY=VALUE"]),
        ("plan.step_time.x=1", ["plan.step_time", "not a table"]),
    ]:
        proc = subprocess.run(
            [*script, "--backends", "lip", "--set", setting],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode == 2, (setting, proc.stderr)
        assert "Traceback" not in proc.stderr, proc.stderr
        for word in named:
            assert word in proc.stderr, (setting, proc.stderr)


def test_push_margin_check_above_lists_what_survives_past_the_first_failure():
    """``--check-above N`` runs the N grid impulses above each first failure and lists
    those survived: exactly the ones that a run of each, made here, survives. The case
    is one whose margin is no clean edge (the robot, tracking, inward at 70 % of the step
    with the three recommended keys: it loses 16.5 N s, survives 17.0)."""
    import re
    import subprocess
    import sys

    from biped_dcm.scenario import load_scenario
    from biped_dcm.sweep import Case
    from biped_dcm.sweep.bisection import survives

    settings = [
        "stepping.double_support_min=0.05", "robot.cmp_strategy=true", "robot.contact_weight=1e4"
    ]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "push_margin.py"), "--backends", "mujoco",
         "--estimators", "kinematic_inertial", "--stepping", "on", "--controllers",
         "tracking", "--directions", "right", "--starts", "1.7", "--tolerance", "0.5",
         "--max-impulse", "24", "--jobs", "2", "--check-above", "3", "--set", *settings],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    row = next(line for line in lines if line.startswith("tracking"))
    hi = float(re.findall(r"\d+\.\d+", row)[1])
    after = lines[lines.index(next(x for x in lines if x.startswith("above each"))) + 1]
    assert after.startswith("mujoco stepping") and "right" in after, after
    listed = [float(v) for v in re.findall(r"\d+\.\d+", after.split(":", 1)[1])]
    sc = load_scenario(
        ROOT / "scenarios" / "push_forward_tracking.toml",
        [*settings, "stepping.enabled=true"],
    )
    case = Case(270.0, (1.7 - 1.2) / 0.8, 1.7, 0.1)
    expected = [hi + 0.5 * i for i in (1, 2, 3) if survives(sc, case, hi + 0.5 * i).survived]
    assert listed == expected and listed, (row, after, expected)
