"""Which foot does what when: the contact schedule of a DCM plan on a two-legged robot.

Pure numpy. Step k of the plan puts the support on footprint k. The other foot swings
from where it stood to footprint k+1 (for the last step: beside the last footprint, so
the robot ends standing on both feet). With a double support D, the swing of step k >= 1
starts D after the step starts (while the reference ZMP ramps onto the new foot); the
swing of step 0 starts at t = 0, when the initial weight shift has put the DCM on the
plan's start value over footprint 0.

The robot starts standing with its first support foot on footprint 0 and the other foot
``stance_width`` beside it, on the side of footprint 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biped_dcm.planner import DcmPlan

#: The two feet, in the order of every per-foot array of the project.
SIDES = ("left", "right")


def other(side: str) -> str:
    """The other foot."""
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class StepContacts:
    """The feet during step ``index``.

    Attributes:
        index: step index.
        support: side on footprint ``index``.
        swing: the other side.
        support_xy: footprint ``index`` (2,) [m].
        swing_from: where the swing foot lifts off (2,) [m].
        swing_to: where it lands (2,) [m].
        t_start: step start [s]; double support until ``t_liftoff``.
        t_liftoff: swing start [s].
        t_touchdown: swing end = step end [s].
    """

    index: int
    support: str
    swing: str
    support_xy: np.ndarray
    swing_from: np.ndarray
    swing_to: np.ndarray
    t_start: float
    t_liftoff: float
    t_touchdown: float


@dataclass(frozen=True)
class GaitSchedule:
    """Per-step contacts and the initial feet."""

    steps: tuple[StepContacts, ...]
    initial_feet: dict[str, np.ndarray]
    final_feet: dict[str, np.ndarray]

    def step_at(self, t: float) -> StepContacts | None:
        """The step running at ``t`` [s], or ``None`` after the last one."""
        for s in self.steps:
            if t < s.t_touchdown:
                return s
        return None


def gait_schedule(plan: DcmPlan, stance_width: float) -> GaitSchedule:
    """The contact schedule of ``plan`` for feet ``stance_width`` [m] apart when side by side.

    The first support foot is the right one when footprint 1 lies to the left of
    footprint 0 (larger y), the left one otherwise.
    """
    fp = np.asarray(plan.footsteps, dtype=float)
    first = "right" if fp[1, 1] > fp[0, 1] else "left"
    lateral = np.array([0.0, stance_width if first == "right" else -stance_width])
    feet = {first: fp[0].copy(), other(first): fp[0] + lateral}
    initial = {k: v.copy() for k, v in feet.items()}
    steps = []
    support = first
    for k in range(plan.n_steps):
        swing = other(support)
        if k + 1 < plan.n_steps:
            target = fp[k + 1].copy()
        else:
            # Beside the last footprint: the left foot to its left, the right to its right
            # (on walkable footprints that is the side the swing foot came from; with a
            # footprint straight ahead of the previous one it keeps the feet uncrossed).
            side_sign = 1.0 if swing == "left" else -1.0
            target = fp[k] + np.array([0.0, side_sign * stance_width])
        t0, t1 = plan.step_start(k), plan.step_end(k)
        lift = t0 + float(plan.double_supports[k])
        steps.append(
            StepContacts(k, support, swing, fp[k].copy(), feet[swing].copy(), target, t0, lift, t1)
        )
        feet[swing] = target
        support = swing
    return GaitSchedule(tuple(steps), initial, {k: v.copy() for k, v in feet.items()})
