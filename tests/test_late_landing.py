"""The support phase's late landing (step adjustment on): a swing foot still in the air at
its planned touch-down stays a swing foot until it is sensed on the ground, within a
bounded wait; without the wait the plan's timing decides, as before."""

from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from biped_dcm.backends.mujoco_phase import TOUCHDOWN_FORCE, SupportPhase
from biped_dcm.gait import SIDES, gait_schedule
from biped_dcm.planner import DcmPlan

OMEGA = 4.15
WAIT = 0.08


class FakeEstimator:
    """Sole poses at heights the test sets (the phase reads them when a foot lands)."""

    def __init__(self) -> None:
        self.height = {s: 0.0 for s in SIDES}

    def sole_pose(self, side: str) -> pin.SE3:
        return pin.SE3(np.eye(3), np.array([0.0, 0.0, self.height[side]]))


def _phase(wait: float):
    plan = DcmPlan(
        np.array([[0.0, 0.0], [0.3, 0.3], [0.6, 0.0], [0.9, 0.3]]), 1.0, OMEGA,
        double_support=0.2,
    )  # fmt: skip
    gait = gait_schedule(plan, 0.3)
    phase = SupportPhase(gait, (0.22, 0.12), wait)
    est = FakeEstimator()
    for side in SIDES:
        phase.land(side, est.sole_pose(side))
    return gait, phase, est


def _run(phase, est, t0, t1, loads, height, dt=0.001):
    """Update the phase from t0 to t1; ``loads(t)`` the swing foot's sensed load [N],
    ``height(t)`` its sole's estimated height [m]. Returns the supports seen."""
    seen = []
    swing = phase.gait.steps[1].swing
    for i in range(int(round((t1 - t0) / dt))):
        t = t0 + i * dt
        fz = np.full(2, 200.0)
        fz[SIDES.index(swing)] = loads(t)
        est.height[swing] = height(t)
        seen.append((t, phase.update(t, SimpleNamespace(foot_fz=fz), est)))
    return seen


def test_late_swing_stays_swing_until_sensed_contact():
    gait, phase, est = _phase(WAIT)
    step = gait.steps[1]
    t_td, t_land = step.t_touchdown, step.t_touchdown + 0.03
    seen = _run(phase, est, 1.25, t_td + 0.1, lambda t: 200.0 * (t >= t_land),
                lambda t: 0.0 if t >= t_land else 0.01)  # fmt: skip
    for t, sup in seen:
        if step.t_liftoff <= t < t_land:
            assert sup.step is step and sup.stance == (step.support,), t
        elif t >= t_land:
            assert step.swing in sup.stance and sup.step.index == 2, t
    landing = [td for td in phase.touchdowns if td[1] == step.swing]
    assert len(landing) == 1 and abs(landing[0][0] - t_land) < 1e-9
    assert landing[0][3][2] == 0.0  # landed where the sole was sensed on the ground


def test_wait_is_bounded():
    gait, phase, est = _phase(WAIT)
    step = gait.steps[1]
    seen = _run(phase, est, 1.25, step.t_touchdown + 0.15, lambda t: 0.0, lambda t: 0.01)
    for t, sup in seen:
        if t >= step.t_touchdown + WAIT - 1e-9:
            assert step.swing in sup.stance, t  # the plan's timing took over
    assert phase.touchdowns[-1][0] >= step.t_touchdown + WAIT - 1e-9


def test_without_wait_the_plan_decides():
    gait, phase, est = _phase(0.0)
    step = gait.steps[1]
    seen = _run(phase, est, 1.25, step.t_touchdown + 0.05, lambda t: 0.0, lambda t: 0.01)
    for t, sup in seen:
        assert (step.swing in sup.stance) == (t >= step.t_touchdown - 1e-9), t
    assert abs(phase.touchdowns[-1][0] - step.t_touchdown) < 1e-3


def test_load_ends_the_wait():
    gait, phase, est = _phase(WAIT)
    step = gait.steps[1]
    t_land = step.t_touchdown + 0.01
    _run(phase, est, 1.25, step.t_touchdown + 0.05,
         lambda t: (TOUCHDOWN_FORCE + 1.0) * (t >= t_land), lambda t: 0.01)  # fmt: skip
    assert abs(phase.touchdowns[-1][0] - t_land) < 1e-9
