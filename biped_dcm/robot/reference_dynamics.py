"""Dynamics of the joint setpoint, for the position joint level (Pinocchio).

:class:`StaticTorques`: what the joints carry when the robot stands still at ``q`` with
its weight shared between the stance soles.

The floating-base gravity vector ``g(q)`` (Pinocchio) splits into base rows ``g_b`` (6)
and joint rows ``g_j`` (12). With all the weight on one sole, its contact wrench ``f``
(sole frame, world-aligned) balances the base rows, ``J_b^T f = g_b`` (``J_b``: the
sole Jacobian's six base columns, invertible), and the joints carry
``tau = g_j - J_j^T f``. With two soles, each one's single-sole solution weighted by its
share of the load (the shares summing to one) balances the base as well.

The position joint level adds ``tau / kp`` to the servos' setpoints (the servos' sag
under the robot's weight, compensated).

:class:`MultibodyOffset`: the CoP shift ``(e_z x dL/dt) / (m g)`` of the setpoint motion's
centroidal angular momentum ``L`` (about the COM): with it the COM obeys the LIP of ZMP
``p`` when the feet's CoP is at ``p`` plus the shift. ``dL/dt`` is the difference of
``L(q_ref, v_ref)`` over a tick, low-pass filtered (time constant ``filter``).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from biped_dcm.lip import GRAVITY
from biped_dcm.robot.model import SIDES, RobotModel


class StaticTorques:
    """Static joint torques (module doc).

    Args:
        robot: the robot model.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()
        self._idx_v = np.asarray(robot.pin_idx_v)

    def torques(self, q: np.ndarray, shares: dict[str, float]) -> np.ndarray:
        """``(12,)`` joint torques [N m] (``robot.joint_names`` order) at Pinocchio ``q``
        with the load ``shares`` (side -> share, summing to one) on the soles."""
        m, d = self.model, self.data
        g = pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        tau = g.copy()
        for side in SIDES:
            share = shares.get(side, 0.0)
            if share <= 0.0:
                continue
            jac = pin.getFrameJacobian(
                m, d, self.robot.sole_frame_ids[side], pin.LOCAL_WORLD_ALIGNED
            )
            f = np.linalg.solve(jac[:, :6].T, g[:6])
            tau -= share * (jac.T @ f)
        return tau[self._idx_v]


class MultibodyOffset:
    """The multibody CoP offset of the setpoint motion (module doc).

    Args:
        robot: the robot model.
        dt: the tick [s].
        filter: time constant of the dL/dt low-pass filter [s] (> 0).
    """

    def __init__(self, robot: RobotModel, dt: float, filter: float = 0.01) -> None:
        self.model = robot.pin_model
        self.data = self.model.createData()
        self.dt = dt
        self.alpha = -math.expm1(-dt / filter)
        self.weight = float(sum(i.mass for i in self.model.inertias)) * GRAVITY
        self._last: np.ndarray | None = None
        self.ldot = np.zeros(3)

    def update(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The offset (2,) [m], world frame, after this tick's setpoint ``q``, ``v``."""
        hg = pin.computeCentroidalMomentum(self.model, self.data, q, v)
        ang = np.array(hg.angular)
        if self._last is not None:
            raw = (ang - self._last) / self.dt
            self.ldot += self.alpha * (raw - self.ldot)
        self._last = ang
        return np.array([-self.ldot[1], self.ldot[0]]) / self.weight


class AnkleTorques:
    """Ankle torques that put one stance sole's CoP at a given point (static foot)."""

    def __init__(self, robot: RobotModel, omega: float) -> None:
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()
        self.omega = omega
        self.mass = robot.total_mass
        self._idx_v = np.asarray(robot.pin_idx_v)
        self.ankle_v = {
            side: [int(self._idx_v[robot.joint_names.index(f"{side}_{n}")]) for n in ("ankle_pitch", "ankle_roll")]
            for side in SIDES
        }

    def torques(self, q, side, cop, com, p_lip, fz=None):
        m, d = self.model, self.data
        g = pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        fid = self.robot.sole_frame_ids[side]
        jac = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        o = d.oMf[fid].translation
        w2 = self.omega**2
        fz = self.mass * GRAVITY if fz is None else fz
        f = np.array([self.mass * w2 * (com[0] - p_lip[0]), self.mass * w2 * (com[1] - p_lip[1]), fz])
        r = np.array([cop[0] - o[0], cop[1] - o[1], 0.0])
        wrench = np.concatenate([f, np.cross(r, f)])
        tau = g - jac.T @ wrench
        return tau[self.ankle_v[side]]

    def torques_f(self, q, side, cop, f):
        m, d = self.model, self.data
        g = pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        fid = self.robot.sole_frame_ids[side]
        jac = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        o = d.oMf[fid].translation
        r = np.array([cop[0] - o[0], cop[1] - o[1], 0.0])
        wrench = np.concatenate([f, np.cross(r, f)])
        tau = g - jac.T @ wrench
        return tau[self.ankle_v[side]]


class KinematicCom:
    """The whole-body COM from the joint encoders alone, the sole of ``side`` standing at
    a given pose."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()

    def com(self, q, side, rot, pos):
        m, d = self.model, self.data
        c = pin.centerOfMass(m, d, q)
        pin.updateFramePlacements(m, d)
        sole = d.oMf[self.robot.sole_frame_ids[side]]
        r = rot @ sole.rotation.T
        return pos + r @ (c - sole.translation)
