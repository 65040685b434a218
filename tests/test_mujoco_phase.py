"""The support phase's early touch-down (biped_dcm.backends.mujoco_phase): a swing foot
late in its swing becomes a stance foot when its sensed load passes TOUCHDOWN_FORCE and
its sole is estimated near the floor; a load read with the sole high up (the foot's own
inertia in a fast swing) is no landing. A swing foot still in the air when its step ends
(a late landing) stays a swinging foot through the next double support until it is
down, and the targets go on with its swing meanwhile."""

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


def start_double_support(gait, height: float, fz_late: float = 0.0):
    """The first tick of step 2's double support with step 1's swing foot (step 2's support
    foot) ``height`` above the floor and loaded ``fz_late``: (step 2, the support phase,
    the sole poses, the fake estimator)."""
    step1, step2 = gait.steps[1], gait.steps[2]
    phase = SupportPhase(gait, (0.22, 0.12))
    poses = {s: pin.SE3(np.eye(3), np.zeros(3)) for s in SIDES}
    for s in SIDES:
        phase.land(s, poses[s])
    est = FakeEstimator(poses)
    fz = [0.0, 0.0]
    fz[SIDES.index(step1.support)] = 250.0
    t = step1.t_liftoff + 0.01
    phase.update(t, estimate(t, fz), est)
    assert phase.current.stance == (step1.support,)
    poses[step1.swing] = pin.SE3(np.eye(3), np.array([0.6, 0.0, height]))
    fz[SIDES.index(step1.swing)] = fz_late
    t = step2.t_start
    phase.update(t, estimate(t, fz), est)
    return step2, phase, poses, est, fz


def test_a_sole_down_when_its_step_ends_is_a_stance_sole(gait):
    """The plain walk's case: the swing has put the sole on the floor (unloaded yet)."""
    step, phase, *_ = start_double_support(gait, 0.001)
    assert phase.current.stance == (step.support, step.swing)


def test_a_sole_still_in_the_air_lands_late(gait):
    """30 mm up at the end of its step (a hurried swing that did not get down): the other
    foot stands alone until the late foot is down, then both (and that is latched)."""
    step, phase, poses, est, fz = start_double_support(gait, 0.030)
    assert step.support == gait.steps[1].swing
    assert phase.current.stance == (step.swing,)
    t = 0.5 * (step.t_start + step.t_liftoff)
    poses[step.support] = pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.004]))
    phase.update(t, estimate(t, fz), est)
    assert phase.current.stance == (step.support, step.swing)
    assert phase.current.changed
    # landed where it came down, not where it was when the step ended
    assert phase.landed[step.support].translation[2] == pytest.approx(0.004)
    poses[step.support] = pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.03]))  # a bounce
    phase.update(t + 0.001, estimate(t + 0.001, fz), est)
    assert phase.current.stance == (step.support, step.swing)


def test_a_load_is_a_late_landing_too(gait):
    step, phase, *_ = start_double_support(gait, 0.030, fz_late=TOUCHDOWN_FORCE + 1.0)
    assert phase.current.stance == (step.support, step.swing)


def test_a_late_landing_ends_with_the_double_support(gait):
    """From the step's lift-off on its support foot is taken as down, as the plan has it."""
    step, phase, poses, est, fz = start_double_support(gait, 0.030)
    t = step.t_liftoff + 0.001
    phase.update(t, estimate(t, fz), est)
    assert phase.current.stance == (step.support,)


def test_the_targets_go_on_with_the_late_swing(gait):
    """While a foot lands late, the IK's limb 1 is the standing foot and the joint level's
    swing task is the late foot's, at its swing's end."""
    from biped_dcm.backends.mujoco_targets import Targets

    step1 = gait.steps[1]
    phase = SupportPhase(gait, (0.22, 0.12))
    poses = {s: pin.SE3(np.eye(3), np.zeros(3)) for s in SIDES}
    for s in SIDES:
        phase.land(s, poses[s])
    est = FakeEstimator(poses)
    targets = Targets(gait, phase, 0.57, 0.05)
    fz = [0.0, 0.0]
    fz[SIDES.index(step1.support)] = 250.0
    t = step1.t_liftoff + 0.01
    sup = phase.update(t, estimate(t, fz), est)
    mid = targets.build(t, sup, estimate(t, fz))
    assert mid.swing is not None and mid.swing.side == step1.swing
    poses[step1.swing] = pin.SE3(np.eye(3), np.array([0.6, 0.0, 0.03]))
    t = gait.steps[2].t_start + 0.002
    sup = phase.update(t, estimate(t, fz), est)
    step2 = sup.step
    assert sup.stance == (step2.swing,)
    tgt = targets.build(t, sup, estimate(t, fz))
    assert tgt.stance == step2.swing
    assert tgt.swing is not None and tgt.swing.side == step2.support
    end = np.array([*step1.swing_to, 0.0])
    np.testing.assert_allclose(tgt.swing.position, end)
    np.testing.assert_allclose(tgt.swing_pose[1], end)
