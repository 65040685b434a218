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

:class:`SmoothSetpoint`: the multibody CoP offset ``(e_z x dL/dt) / (m g)`` of the
setpoint motion's centroidal angular momentum ``L`` (about the COM): with it the COM
obeys the LIP of ZMP ``p`` when the feet's CoP is at ``p`` plus the offset. ``dL/dt``
is that of the setpoint passed through a critically damped filter, from the filter's
own velocity and acceleration (``A_g a + dA_g v``): a difference quotient of ``L``
would turn the setpoint's tick-to-tick noise (the estimate's, through the COM target)
into an offset ``1 / dt`` larger.

:class:`AnkleTorques`: the ankle torques that make a stance sole's ground reaction have
its CoP at a chosen point. The foot is the last body of its leg, so at rest the ankle
rows of the equations of motion read ``tau = g_a(q) - J_a^T w``: ``g_a`` the gravity
torque of the foot itself (the generalised gravity's ankle rows), ``J_a`` the ankle
columns of the sole frame's Jacobian (world-aligned) and ``w = (f, (p - o) x f)`` the
ground wrench at the sole origin ``o`` for the force ``f`` applied at the CoP ``p`` (on
the sole's plane). The position joint level makes a stance ankle's servo deliver that
torque.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from biped_dcm.lip import GRAVITY
from biped_dcm.robot.model import SIDES, RobotModel
from biped_dcm.robot.stabilizer import CriticallyDamped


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


class SmoothSetpoint:
    """The joint setpoint through a critically damped filter
    (:class:`~biped_dcm.robot.stabilizer.CriticallyDamped`, on the configuration
    manifold: the error in the tangent space at the new setpoint), and the multibody
    offset of the filtered motion from its own acceleration,
    ``dL/dt = (A_g a + dA_g v)_angular`` (no difference quotient of the setpoint).

    Args:
        robot: the robot model.
        omega: the filter's frequency [1/s].
    """

    def __init__(self, robot: RobotModel, omega: float) -> None:
        self.model = robot.pin_model
        self.data = self.model.createData()
        self.law = CriticallyDamped(omega)
        self.weight = float(sum(i.mass for i in self.model.inertias)) * GRAVITY
        self.q: np.ndarray | None = None
        self.v = np.zeros(self.model.nv)
        self.a = np.zeros(self.model.nv)
        self.ldot = np.zeros(3)

    def update(self, q_ref: np.ndarray, dt: float, jump: bool = False) -> np.ndarray:
        """Advance by ``dt`` towards the setpoint ``q_ref``; returns the offset (2,) [m]
        of the filtered motion (world frame). :attr:`q`, :attr:`v`, :attr:`a` hold the
        filtered configuration, velocity and (mean over the tick) acceleration.
        ``jump``: the setpoint jumped without moving (a contact switch re-frames the IK
        by millimetres): the filter keeps its error to the setpoint instead of
        following the jump."""
        if self.q is None:
            self.q = q_ref.copy()
            self._e = np.zeros(self.model.nv)
        e = self._e if jump else pin.difference(self.model, q_ref, self.q)
        e, self.v, self.a = self.law.step(e, self.v, dt)
        self._e = e
        self.q = pin.integrate(self.model, q_ref, e)
        pin.computeCentroidalMomentumTimeVariation(self.model, self.data, self.q, self.v, self.a)
        self.ldot[:] = np.asarray(self.data.dhg.angular)
        return np.array([-self.ldot[1], self.ldot[0]]) / self.weight


class AnkleTorques:
    """Ankle torques for a chosen CoP of each stance sole (module doc).

    Args:
        robot: the robot model.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()
        idx_v = np.asarray(robot.pin_idx_v)
        #: Pinocchio velocity index of (ankle pitch, ankle roll) of each side.
        self.ankle_v = {
            side: idx_v[[robot.joint_names.index(f"{side}_ankle_{n}") for n in ("pitch", "roll")]]
            for side in SIDES
        }

    def torques(self, q: np.ndarray, soles: dict) -> dict[str, np.ndarray]:
        """``{side: (pitch, roll) torque [N m]}`` at Pinocchio ``q`` for ``soles``:
        ``{side: (cop (2,) [m, world], force (3,) [N, world, the ground's on the sole])}``."""
        m, d = self.model, self.data
        g = pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        out = {}
        for side, (cop, force) in soles.items():
            fid = self.robot.sole_frame_ids[side]
            jac = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            o = d.oMf[fid].translation
            f = np.asarray(force, dtype=float)
            r = np.array([cop[0] - o[0], cop[1] - o[1], 0.0])
            wrench = np.concatenate([f, np.cross(r, f)])
            cols = self.ankle_v[side]
            out[side] = g[cols] - jac[:, cols].T @ wrench
        return out
