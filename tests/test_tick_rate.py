"""The robot walks as well at a 0.5 ms tick as at 1 ms: nothing in the joint level or the
state estimator is tuned to one tick length.

walk_section4_tracking and its 0.5 ms twin (scenarios/walk_section4_tracking_halfms.toml,
identical but for ``[sim] dt``) run closed loop on the default (kinematic-inertial)
estimator; the backend hands its tick and its running model's limits to the whole-body
controller, the estimator's debouncing and velocity fusion are in seconds, and the robot
metrics at 0.5 ms (the estimate's error against the truth among them) are no worse than
at 1 ms by more than a quarter plus 0.5 mm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import biped_dcm.loop as loop
from biped_dcm.recording import NullRecorder
from biped_dcm.results import summarize
from biped_dcm.robot.limits import joint_level_limits
from biped_dcm.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
METRICS = (
    "dcm_error_rms", "zmp_cop_rms", "touchdown_error_max", "estimate_dcm_error_rms",
    "estimate_com_error_rms",
)  # fmt: skip


def run(path: Path) -> tuple[dict, object]:
    """The results summary of one scenario and the backend that ran it."""
    sc = load_scenario(path)
    backend = loop.make_backend(sc, loop.build_plan(sc))
    log = loop.run_scenario(sc, NullRecorder(loop.n_ticks_for(sc), sc.sim.dt), backend=backend)
    return summarize(log), backend


@pytest.fixture(scope="module")
def runs():
    """Both walks, at 1 ms and at 0.5 ms."""
    return {
        dt: run(SCENARIOS / f"walk_section4_tracking{suffix}.toml")
        for dt, suffix in ((1e-3, ""), (5e-4, "_halfms"))
    }


def test_the_half_ms_twin_differs_only_in_its_tick():
    """The 0.5 ms scenario is walk_section4_tracking with another [sim] dt, nothing else."""
    one = load_scenario(SCENARIOS / "walk_section4_tracking.toml")
    half = load_scenario(SCENARIOS / "walk_section4_tracking_halfms.toml")
    assert (one.sim.dt, half.sim.dt) == (1e-3, 5e-4)
    for field in ("backend", "model", "plan", "controller", "robot", "pushes", "expect"):
        assert getattr(one, field) == getattr(half, field), field


def test_backend_hands_its_tick_and_its_models_limits_to_the_joint_level(runs, robot):
    """The controller runs at the scenario's tick and with the torque range and friction
    of the MuJoCo model being simulated (the actuators turned into motors)."""
    for dt, (_, backend) in runs.items():
        wbc = backend.wbc
        assert wbc.dt == dt == backend.model.opt.timestep
        limits = joint_level_limits(backend.model, robot)
        np.testing.assert_array_equal(wbc.limits.torque_min, limits.torque_min)
        np.testing.assert_array_equal(wbc.limits.torque_max, limits.torque_max)
        assert wbc.limits.friction == limits.friction


def test_half_ms_walks_as_well_as_1_ms(runs):
    """Neither run falls, and the 0.5 ms DCM error, ZMP-CoP error and touch-down error are
    at most 1.25 x the 1 ms ones + 0.5 mm."""
    one, half = runs[1e-3][0], runs[5e-4][0]
    assert one["sensing"]["estimator"] == half["sensing"]["estimator"] == "kinematic_inertial"
    assert not one["fell"] and not half["fell"]
    for key in METRICS:
        a, b = one["metrics"][key], half["metrics"][key]
        assert b <= 1.25 * a + 5e-4, f"{key}: {b:.5f} m at 0.5 ms vs {a:.5f} m at 1 ms"
