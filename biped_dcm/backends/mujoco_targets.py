"""What the IK and the joint level are asked for in one tick: stance sole, swing sole,
trunk and COM.

- the stance sole (limb 1 of the IK): where it landed;
- the other sole: on its swing spline while it swings (level), else where it landed;
- the trunk: upright (the IK's default);
- the COM (3D): at the *estimated* horizontal COM and the plan's COM height. The COM is
  moved by the ground reaction, i.e. by the CoP the joint level realises; the DCM
  controller closes the loop on it. A COM reference of its own would be a second
  opinion (measured: docs/design.md#com-target).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from biped_dcm.backends.mujoco_estimate import Estimate
from biped_dcm.backends.mujoco_phase import Support, SupportPhase
from biped_dcm.errors import IKInputError
from biped_dcm.gait import GaitSchedule, StepContacts, other
from biped_dcm.robot.wbc import SwingTask
from biped_dcm.swing import SWING_HORIZONTAL_FRACTION, RetargetedSwing, SwingTrajectory

_IDENTITY3 = np.eye(3)
_IDENTITY3.setflags(write=False)


@dataclass
class TickTargets:
    """The references of one tick (world frame).

    Attributes:
        stance: the IK's limb 1 (its sole fixed).
        stance_pose: ``(rotation (3, 3), position (3,))`` of its sole.
        com: ``(3,)`` COM reference [m].
        swing_pose: ``(rotation, position)`` of the other sole.
        swing: the swing sole's task for the joint level while it swings, else ``None``.
    """

    stance: str
    stance_pose: tuple[np.ndarray, np.ndarray]
    com: np.ndarray
    swing_pose: tuple[np.ndarray, np.ndarray]
    swing: SwingTask | None


class Targets:
    """Builds the tick's :class:`TickTargets` (see the module doc).

    Args:
        gait: the contact schedule.
        phase: the support phase (where the feet landed).
        com_height: the plan's COM height [m].
        swing_clearance: the swing sole's height at mid-swing [m].
        horizontal_fraction: share of the swing time in which the swing sole moves
            horizontally (:class:`~biped_dcm.swing.SwingTrajectory`).
    """

    def __init__(
        self,
        gait: GaitSchedule,
        phase: SupportPhase,
        com_height: float,
        swing_clearance: float,
        horizontal_fraction: float = SWING_HORIZONTAL_FRACTION,
    ) -> None:
        self.gait = gait
        self.phase = phase
        self.com_height = com_height
        self.swing_clearance = swing_clearance
        self.horizontal_fraction = horizontal_fraction
        self._swing: SwingTrajectory | None = None
        self._swing_step = -1

    def build(self, t: float, support: Support, est: Estimate) -> TickTargets:
        """The targets at time ``t`` [s] for ``support``, from the estimate.

        Raises:
            IKInputError: the estimated COM is not finite.
        """
        com = est.com
        com_target = np.array([com[0], com[1], self.com_height])
        if not math.isfinite(com_target[0] + com_target[1]):
            msg = f"com must be a finite (3,) position [m], got {com_target!r}"
            raise IKInputError(msg, "com")
        landed = self.phase.landed_arrays
        step, stance = support.step, support.stance
        swing = None
        if support.landing_late is not None:
            # A late landing (SupportPhase.landing_late): the last step's swing goes on
            # to its end, where it meets the floor, the other foot standing.
            limb1 = step.swing
            swing = self._late_task(step, t)
            swing_pose = (_IDENTITY3, swing.position)
        elif step is not None and step.swing not in stance:
            limb1 = step.support
            swing = self._swing_task(step, t)
            swing_pose = (_IDENTITY3, swing.position)  # level, on the spline
        elif step is not None:
            limb1 = step.support
            swing_pose = landed[step.swing]
        else:
            limb1 = self.gait.steps[-1].support if self.gait.steps else "left"
            swing_pose = landed[other(limb1)]
        return TickTargets(limb1, landed[limb1], com_target, swing_pose, swing)

    def retarget(self, t: float, gait: GaitSchedule) -> None:
        """Follow a re-made gait (step adjustment): a swing running at ``t`` [s] is
        re-aimed at its step's new footprint and touch-down time (position and velocity
        continuous)."""
        self.gait = gait
        step = gait.step_at(t)
        if self._swing is None or step is None or step.index != self._swing_step:
            return
        end = np.array([step.swing_to[0], step.swing_to[1], 0.0])
        same = np.array_equal(end, self._swing.end) and step.t_touchdown == self._swing.t_end
        if not same and step.t_liftoff <= t < step.t_touchdown:
            self._swing = RetargetedSwing(self._swing, t, end, step.t_touchdown)

    def _late_task(self, step: StepContacts, t: float) -> SwingTask:
        """The swing task of ``step``'s support foot while it lands late: the last step's
        swing, past its end (its end pose, at rest)."""
        swing = self._swing
        if swing is None or self._swing_step != step.index - 1:  # no swing of its own
            pose = self.phase.landed[step.support]
            return SwingTask(step.support, pose.translation.copy(), np.zeros(3), np.zeros(3))
        sample = swing.sample(t)
        settled = isinstance(swing, RetargetedSwing) and t >= swing.horizontal_end
        return SwingTask(
            step.support, sample.position, sample.velocity, sample.acceleration, settled
        )

    def _swing_task(self, step: StepContacts, t: float) -> SwingTask:
        if self._swing_step != step.index:
            start = self.phase.landed[step.swing].translation.copy()
            end = np.array([step.swing_to[0], step.swing_to[1], 0.0])
            self._swing = SwingTrajectory(
                start,
                end,
                step.t_liftoff,
                step.t_touchdown - step.t_liftoff,
                self.swing_clearance,
                horizontal_fraction=self.horizontal_fraction,
            )
            self._swing_step = step.index
        swing = self._swing
        sample = swing.sample(t)
        settled = isinstance(swing, RetargetedSwing) and t >= swing.horizontal_end
        return SwingTask(step.swing, sample.position, sample.velocity, sample.acceleration, settled)
