"""Every script in ``scripts/`` runs with its smallest arguments, so none rots.

Each run is a subprocess (as a user runs it) and must exit 0 and print what it is for;
figures are not checked (benchmarks are measured, not timed, here). Scripts with a test
of their own elsewhere are listed in :data:`TESTED_ELSEWHERE`; a new script that is in
neither table fails :func:`test_every_script_is_smoke_tested`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"

#: A robot scenario of one short step: the smallest thing a robot benchmark can run.
TINY_ROBOT = """\
name = "tiny_robot"
backend = "mujoco"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.1, -0.3]]
step_time = 0.5
double_support = 0.1
[controller]
kind = "tracking"
[sim]
settle = 0.1
[robot]
weight_shift = 0.2
"""

#: script -> (arguments, a text its output must contain); ``{tmp}`` and ``{tiny}`` are
#: filled in per test.
SMOKE = {
    "bench.py": (["--repetitions", "1", "{tiny}"], "ratio loop / bare tick"),
    "bench_ik.py": (["--repetitions", "1"], "iterations / tick"),
    "ik_fig14.py": (["--rrd", "{tmp}/fig14.rrd"], "wrote"),
    "results_table.py": (["{tmp}/results"], "| tiny_robot | tracking |"),
    "trace_run.py": (["{tiny}", "--push", "0.3", "0.1", "90", "1", "--to", "0.5"], "est z"),
    "sensing_limits.py": (
        [
            "{tiny}",
            "--controllers",
            "tracking",
            "--settings",
            "latency",
            "--max-latency",
            "0.001",
            "--jobs",
            "1",
        ],
        "walks at",
    ),
}

#: Scripts whose smoke (or full) run is a test in another file.
TESTED_ELSEWHERE = {
    "fuzz_scenarios.py": "tests/test_fuzz.py",
    "push_margin.py": "tests/test_push_margin.py",
    "bench_sweep.py": "tests/test_sweep.py",
    "sweep_picture.py": "tests/test_sweep.py",  # opt-in there: needs a headless viewer
    "bench_estimator.py": "tests/test_sensing.py",
}


def test_every_script_is_smoke_tested():
    scripts = {p.name for p in SCRIPTS.glob("*.py")}
    missing = scripts - SMOKE.keys() - TESTED_ELSEWHERE.keys()
    assert not missing, f"scripts without a smoke test: {sorted(missing)}"
    for name, test in TESTED_ELSEWHERE.items():
        assert name in (ROOT / test).read_text(encoding="utf-8"), (name, test)


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny_robot.toml"
    path.write_text(TINY_ROBOT, encoding="utf-8")
    return path


def _results_folder(tmp_path: Path, tiny: Path) -> None:
    """What results_table.py reads: a check run's --out folder."""
    out = tmp_path / "results"
    subprocess.run(
        [sys.executable, "-m", "biped_dcm.cli", "check", str(tiny), "--out", str(out)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    assert json.loads((out / "tiny_robot.json").read_text())["backend"] == "mujoco"


@pytest.mark.parametrize("script", sorted(SMOKE))
def test_script_runs_with_its_smallest_arguments(script, tmp_path, tiny):
    args, expected = SMOKE[script]
    if script == "results_table.py":
        _results_folder(tmp_path, tiny)
    argv = [a.format(tmp=tmp_path, tiny=tiny) for a in args]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / script), *argv],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert expected in proc.stdout, proc.stdout[-2000:]
    assert "Traceback" not in proc.stderr
