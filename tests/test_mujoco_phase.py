"""The support phase's early touch-down (biped_dcm.backends.mujoco_phase): a swing foot
late in its swing becomes a stance foot when its sensed load passes TOUCHDOWN_FORCE and
its sole is estimated near the floor; a load read with the sole high up (the foot's own
inertia in a fast swing) is no landing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from biped_dcm.backends.mujoco_estimate import Estimate
from biped_dcm.backends.mujoco_phase import (
    EARLY_TOUCHDOWN_FRACTION,
    EARLY_TOUCHDOWN_HEIGHT,
    TOUCHDOWN_FORCE,
    SupportPhase,
)
from biped_dcm.gait import SIDES, gait_schedule
from biped_dcm.loop import build_plan
from biped_dcm.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


class FakeEstimator:
    """Gives each sole the pose it is set to."""

    def __init__(self, poses: dict[str, pin.SE3]) -> None:
        self.poses = poses

    def sole_pose(self, side: str) -> pin.SE3:
        return self.poses[side]


def estimate(t: float, foot_fz) -> Estimate:
    z3, z2 = np.zeros(3), np.zeros(2)
    return Estimate(t, z3, z3, z2, z2, np.zeros(19), np.zeros(18), np.asarray(foot_fz, float))


@pytest.fixture(scope="module")
def gait():
    sc = load_scenario(ROOT / "scenarios" / "walk_section4_tracking.toml")
    return gait_schedule(build_plan(sc), sc.robot.stance_width)


def run_swing(gait, height: float, tilt: float = 0.0):
    """Step 1's swing with the swing foot loaded over TOUCHDOWN_FORCE late in the swing,
    its sole centre ``height`` above the floor and pitched by ``tilt``: the support of
    the tick."""
    step = gait.steps[1]
    phase = SupportPhase(gait, (0.22, 0.12))
    poses = {s: pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.0])) for s in SIDES}
    for s in SIDES:
        phase.land(s, poses[s])
    est = FakeEstimator(poses)
    fz = [0.0, 0.0]
    fz[SIDES.index(step.support)] = 250.0
    phase.update(step.t_liftoff + 0.01, estimate(step.t_liftoff + 0.01, fz), est)
    assert phase.current.stance == (step.support,)
    frac = 0.5 * (1.0 + EARLY_TOUCHDOWN_FRACTION)
    t = step.t_liftoff + frac * (step.t_touchdown - step.t_liftoff)
    poses[step.swing] = pin.SE3(pin.rpy.rpyToMatrix(0.0, tilt, 0.0), np.array([0.3, -0.3, height]))
    fz[SIDES.index(step.swing)] = TOUCHDOWN_FORCE + 10.0
    return step, phase.update(t, estimate(t, fz), est)


def test_loaded_sole_on_the_floor_lands_early(gait):
    step, sup = run_swing(gait, 0.002)
    assert sup.stance == (step.support, step.swing)


def test_loaded_sole_high_up_is_no_landing(gait):
    """45 mm up (what a re-timed swing's decelerating foot read as 30 N): still swinging."""
    step, sup = run_swing(gait, 0.045)
    assert sup.stance == (step.support,)


def test_the_height_is_the_lowest_corners(gait):
    """A tilted sole lands on its edge: its centre may be higher than the bound."""
    hx = 0.11
    tilt = 0.1
    centre = EARLY_TOUCHDOWN_HEIGHT + 0.5 * hx * np.sin(tilt)  # lowest corner 5 mm lower
    step, sup = run_swing(gait, centre, tilt)
    assert sup.stance == (step.support, step.swing)
    step, sup = run_swing(gait, centre + hx * np.sin(tilt), tilt)
    assert sup.stance == (step.support,)
