"""The tick's seams: a backend handed to the loop, a solver failure that is not a fall,
observe() as the one state update and measure() a read."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from biped_dcm.backends.lip import LipBackend
from biped_dcm.backends.mujoco import MujocoBackend
from biped_dcm.errors import IKError
from biped_dcm.loop import build_plan, n_ticks_for, run_scenario
from biped_dcm.recording import NullRecorder
from biped_dcm.results import evaluate, summarize
from biped_dcm.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


class _FailingLip(LipBackend):
    """The point mass whose 'solver' fails on tick ``fail_at`` (the robot upright)."""

    fail_at = 500

    def advance(self, zmp, push) -> None:
        if self.tick == self.fail_at:
            raise IKError("com", 1e-3, self.t, 20, "iteration limit reached")
        super().advance(zmp, push)


def test_a_solver_failure_without_a_physical_cause_is_an_error_not_a_fall():
    """The run stops at the failure, is not a fall, and says so in its own field; it does
    not pass."""
    sc = load_scenario(SCENARIOS / "lip_double_support_tracking.toml")
    backend = _FailingLip(sc, build_plan(sc))
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt), backend=backend)
    assert log.ticks == _FailingLip.fail_at + 1  # the failing tick was logged, not stepped
    assert not log.fell and log.fall_time is None and log.fall_cause is None
    assert "IK did not converge" in log.error
    result = evaluate(summarize(log), log)
    assert result["error"] == log.error and not result["fell"]
    assert result["passed"] is False
    assert any("run failed at t=0.500 s" in f for f in result["failures"]), result["failures"]
    # The CLI's contract: a run-time failure (exit 3, a CRASH row in check), not bad input.
    from biped_dcm.cli_check import _status
    from biped_dcm.cli_run import run_failed

    assert run_failed(result) and _status(result) == "CRASH"
    bad_file = {"scenario": "x", "path": "x.toml", "passed": False, "error": "x.toml: bad"}
    assert not run_failed(bad_file) and _status(bad_file) == "ERROR"


def test_a_run_without_failure_has_no_error():
    sc = load_scenario(SCENARIOS / "lip_double_support_tracking.toml")
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    result = evaluate(summarize(log), log)
    assert result["error"] is None and result["passed"], result["failures"]


@pytest.fixture(scope="module")
def robot_backend() -> MujocoBackend:
    sc = load_scenario(SCENARIOS / "walk_section4_tracking.toml")
    return MujocoBackend(sc, build_plan(sc))


def test_measure_is_a_read_and_observe_the_update(robot_backend):
    """measure() returns the last observation and changes nothing (support phase,
    landings, MuJoCo's state); observe() at a new time moves the support phase on."""
    b = robot_backend
    first = b.observe()
    support, landed = b.phase.current, dict(b.phase.landed)
    qpos = b.data.qpos.copy()
    for _ in range(3):
        assert b.measure() is first
    assert b.phase.current is support and b.phase.landed == landed
    np.testing.assert_array_equal(b.data.qpos, qpos)
    # The estimate (from the sensors, by default) is of the present state.
    assert np.linalg.norm(first.com - b.data.subtree_com[b.pelvis]) < 0.005
    # Step 0 lifts its swing foot at t = 0 (the weight shift was its double support): the
    # first observation switches from both feet to the support foot, the next keeps it.
    step = b.gait.steps[0]
    assert support.stance == (step.support,) and support.changed
    b.advance(b.support_polygon().centroid, _no_push())
    assert b.phase.current is support  # advance does not observe
    b.observe()
    assert b.phase.current.stance == (step.support,) and not b.phase.current.changed


def _no_push():
    from biped_dcm.pushes import PushSchedule

    return PushSchedule((), 0.001).at(0)


def test_the_sole_size_is_read_from_the_mjcf():
    """The robot's sole size comes from its MJCF's sole boxes, and is the size the scenario
    files' [model] must give on the robot (the defaults)."""
    import mujoco

    from biped_dcm.robot.model import load_mujoco, robot_model

    m, _ = load_mujoco(scene=False)
    box = m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "right_sole_box")]
    assert robot_model().sole_size == (2 * float(box[0]), 2 * float(box[1]))
    from biped_dcm.scenario import ROBOT_SOLE

    sc = load_scenario(SCENARIOS / "walk_section4_tracking.toml")
    assert robot_model().sole_size == pytest.approx((sc.model.sole_length, sc.model.sole_width))
    assert robot_model().sole_size == pytest.approx(ROBOT_SOLE)


#: A plan within the input bounds whose 0.6 m swing (footprint 0 to 2) stalls the IK at 1.78 s with
#: the robot upright (no physical cause): a run error, exit 3 (found by the fuzzer).
_STALLING_STEP = """\
name = "stalling_step"
backend = "mujoco"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.15, 0.3], [0.6, 0.0], [0.9, 0.3], [1.2, 0.0]]
step_time = 1.0
double_support = 0.2
"""


def test_a_run_error_exits_3_with_one_line_on_stderr(tmp_path, capsys):
    from biped_dcm.cli import main

    path = tmp_path / "stalling_step.toml"
    path.write_text(_STALLING_STEP, encoding="utf-8")
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--no-rrd", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3
    assert len(err) == 1 and err[0].startswith(f"biped-dcm: error: {path}: run failed: "), err
    result = json.loads((tmp_path / "out" / "stalling_step.json").read_text())
    assert result["error"] and not result["fell"]
