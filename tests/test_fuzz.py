"""A seeded mutation-fuzz run of ``biped-dcm run`` over the scenarios here
(``scripts/fuzz_scenarios.py``): no traceback, no hang, strict JSON, and every invalid
file is exit 2 with one line naming the key."""

from __future__ import annotations

import importlib.util
import random
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = 20261216
N_LIP, N_ROBOT = 250, 5


def _fuzzer():
    spec = importlib.util.spec_from_file_location(
        "fuzz_scenarios", ROOT / "scripts" / "fuzz_scenarios.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_scenarios"] = module
    spec.loader.exec_module(module)
    return module


fz = _fuzzer()

#: Keys whose bounds depend on each other: a mutation of one may be reported on another.
RELATED = [
    {"plan.step_time", "plan.double_support"},
    {"model.omega", "model.com_height"},
    {"plan.step_time", "plan.dcm_end", "plan.footsteps", "model.com_height", "model.omega"},
    {"sim.dt", "sim.settle", "plan.footsteps", "plan.step_time"},
    {"push", "sim.settle", "plan.step_time", "plan.footsteps"},
    {"controller.zmp_margin", "model.sole_length", "model.sole_width"},
    {"robot", "backend"},
    {"sensing", "backend"},
    {"sensing.latency", "sim.dt"},
]


def _related(mutated: str, named: str) -> bool:
    """Whether an error naming ``named`` is about the mutated key ``mutated``."""

    def base(k: str) -> str:
        return k.split("[")[0]

    if named.startswith(mutated) or mutated.startswith(named):
        return True
    if base(named) == base(mutated) or named.startswith(("(", "line ", "end of")):
        return True
    return any({base(named), base(mutated)} <= group for group in RELATED) or any(
        base(mutated).startswith(g) and base(named) in group for group in RELATED for g in group
    )


@pytest.fixture(scope="module")
def campaign():
    lines: list[str] = []
    return fz.campaign(SEED, N_LIP, N_ROBOT, timeout=60.0, report=lines.append), lines


def test_fuzzed_scenarios_give_no_traceback_hang_or_non_strict_json(campaign):
    """A few hundred mutated point-mass scenarios and a few robot ones: every run ends in
    a documented exit code, without traceback or hang; exit 0/1 leave strict JSON; exit 2
    prints one line ``FILE: KEY: problem``."""
    counts, lines = campaign
    assert counts["files"] == N_LIP + N_ROBOT
    problems = {k: counts[k] for k in ("tracebacks", "hangs", "non_strict_json", "other")}
    assert problems == dict.fromkeys(problems, 0), "\n".join(lines)
    codes = counts["exit_codes"]
    assert set(codes) <= {"0", "1", "2", "3"}
    # The campaign exercises both sides: valid runs and rejected files.
    assert codes.get("2", 0) > 50 and codes.get("0", 0) + codes.get("1", 0) > 20


def test_an_invalid_file_names_the_key_that_was_mutated(campaign):
    """For files broken by a single key mutation, exit 2 names that key (or one whose
    bound depends on it, such as ``double_support`` for ``step_time``)."""
    counts, _ = campaign
    checked = 0
    for mut, res in counts["records"]:
        if res.code != 2 or len(mut.keys) != 1 or mut.ops[0] not in ("replace", "scale", "add"):
            continue
        named = fz.key_of_error(res.err, mut.path)
        assert named is not None, res.err
        assert _related(mut.keys[0], named), (mut.keys, res.err)
        checked += 1
    assert checked > 20


def test_mutations_are_seeded():
    """The same seed gives the same mutants (a failing case can be replayed)."""
    text = (ROOT / "scenarios" / "paper_fig10_push_tracking.toml").read_text()
    rng_a, rng_b = random.Random(3), random.Random(3)
    a = [fz.mutate(text, rng_a).text for _ in range(5)]
    b = [fz.mutate(text, rng_b).text for _ in range(5)]
    assert a == b and len(set(a)) == 5


def test_mangled_set_settings_are_bad_input_never_a_traceback():
    """Random ``--set`` strings (seeded: keys from the scenario files' tables, some
    made up, values of every TOML type and none) over a valid point-mass file: each
    loads or raises the project's bad-input errors, which name the setting (marked
    ``(from --set)``) or a key tied to it; never anything else."""
    from biped_dcm.errors import ScenarioError, UsageError
    from biped_dcm.scenario import load_scenario

    rng = random.Random(SEED)
    keys = [
        "plan.step_time",
        "plan.double_support",
        "controller.kind",
        "controller.b",
        "stepping.enabled",
        "stepping.width_max",
        "stepping.double_support_min",
        "sensing.estimator",
        "robot.cmp_strategy",
        "sim.dt",
        "expect.outcome",
        "push.start",
        "nosuch.key",
        "plan",
        "plan.step_time.deeper",
        "",
        ".",
        "a..b",
    ]
    values = [
        "1",
        "-1",
        "0",
        "1e309",
        "nan",
        "inf",
        "true",
        "yes",
        '"tracking"',
        "'x'",
        "[1.0, 2.0]",
        "[[1.0]]",
        "{a = 1}",
        "",
        "=",
        "1979-05-27",
        '"\\u0000"',
        "[" * 40,
        "0x10",
        "1_000",
    ]
    path = ROOT / "scenarios" / "lip_stepping_small_push.toml"
    for _ in range(300):
        key = rng.choice(keys)
        setting = rng.choice([f"{key}={rng.choice(values)}", key, f"{key} = {rng.choice(values)}"])
        try:
            load_scenario(path, [setting])
        except UsageError as exc:
            assert "--set" in str(exc), (setting, exc)
        except ScenarioError as exc:
            # The file is valid: the error is the setting's, marked as such, or on a
            # key whose bounds depend on the one set.
            named = exc.key.removesuffix(" (from --set)")
            assert exc.key.endswith("(from --set)") or _related(key, named), (setting, exc)
