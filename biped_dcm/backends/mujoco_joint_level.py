"""The joint level: from the IK's joint setpoint and the ZMP command to the motors.

A joint level first sees the tick's IK targets (:meth:`JointLevel.targets`: it may
rewrite them, e.g. a stabiliser's COM and sole setpoints), then takes the estimate, the
setpoint ``(q_ref, v_ref)``, the stance feet, the ZMP command and the swing task, and
returns a :class:`JointCommand`: what MuJoCo's actuators get this tick. Two
implementations: :class:`TorqueQP` (``[robot] joint_level = "torque"``), the whole-body
inverse-dynamics QP (:mod:`biped_dcm.robot.wbc`) with the commanded ZMP as a hard CoP
equality, sending torques to motors, the targets as they are; and
:class:`~biped_dcm.backends.mujoco_position.PositionServos` (``"position"``), the joint
setpoint to the MJCF's position servos with a stabiliser on the sole force sensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from biped_dcm.backends.mujoco_estimate import Estimate
from biped_dcm.backends.mujoco_targets import TickTargets
from biped_dcm.robot.wbc import SwingTask, WholeBodyController


@dataclass
class JointCommand:
    """One tick's command.

    Attributes:
        ctrl: the actuators' controls (12,), MuJoCo order: torques [N m] for motors,
            joint angles [rad] for position servos.
        tau: the joint torques asked for [N m] (what the judge compares with the limits).
        cop: the CoP the joint level asked of the feet (2,) [m].
    """

    ctrl: np.ndarray
    tau: np.ndarray
    cop: np.ndarray


class JointLevel(Protocol):
    """Realises the joint setpoint and the ZMP command through the actuators."""

    def targets(
        self, tgt: TickTargets, est: Estimate, stance: tuple[str, ...], zmp: np.ndarray
    ) -> TickTargets:
        """The IK targets of this tick, from the targets built and the estimate."""

    def command(
        self,
        est: Estimate,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        stance: tuple[str, ...],
        zmp: np.ndarray,
        swing: SwingTask | None,
    ) -> JointCommand:
        """The actuators' command for this tick."""


class TorqueQP:
    """The whole-body QP as the joint level: torques to motors (no acceleration
    feed-forward of the setpoint).

    Args:
        wbc: the whole-body controller.
    """

    def __init__(self, wbc: WholeBodyController) -> None:
        self.wbc = wbc
        self._zero_v = np.zeros(wbc.robot.pin_model.nv)

    def targets(self, tgt, est, stance, zmp) -> TickTargets:
        return tgt

    def command(self, est, q_ref, v_ref, stance, zmp, swing) -> JointCommand:
        sol = self.wbc.solve(est.q, est.v, q_ref, v_ref, self._zero_v, stance, zmp, swing)
        return JointCommand(sol.tau, sol.tau, sol.cop)
