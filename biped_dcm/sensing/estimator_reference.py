"""The kinematic-inertial estimator's tick in numpy: the readable reference of its
compiled kernel (:mod:`biped_dcm.robot.estimator_kernels`), the same mathematics step by
step (:class:`~biped_dcm.sensing.estimator.KinematicInertialEstimator` with
``compiled=False`` runs it; the tests compare the two).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
import pinocchio as pin

from biped_dcm.lip import GRAVITY
from biped_dcm.robot.model import SIDES
from biped_dcm.sensing.estimator_tuning import (
    ANCHOR_LOAD_RATIO,
    CONTACT_OFF,
    CONTACT_ON,
    COP_MIN_LOAD,
    KI_ACCEL,
    KI_KINEMATIC,
    KP_ACCEL,
    KP_KINEMATIC,
    level_rotation,
)
from biped_dcm.sensing.state import StateEstimate

if TYPE_CHECKING:
    from biped_dcm.sensing.estimator import KinematicInertialEstimator


def reference_update(self: KinematicInertialEstimator, t: float, y: np.ndarray) -> StateEstimate:
    """:meth:`KinematicInertialEstimator.update_from_sensors` in numpy: the readable
    reference of the kernel (``self`` the estimator whose state it updates)."""
    lay, dt = self.layout, self.dt
    jp, jv = y[lay.joint_pos], y[lay.joint_vel]
    gyro, accel = y[lay.gyro], y[lay.accel]

    # Leg kinematics in the pelvis frame (the base at the origin, at rest).
    q0, v0 = self._q0, self._v0
    q0[self._idx_q] = jp
    v0[self._idx_v] = jv
    pm, pd = self._pm, self._pd
    pin.centerOfMass(pm, pd, q0, v0)
    com_b, vcom_b = pd.com[0], pd.vcom[0]
    rot_f, sole_b = [], []
    for k in range(2):
        oMi = pd.oMi[self._ankle_joint[k]]
        rot_f.append(oMi.rotation)
        sole_b.append(oMi.translation + oMi.rotation @ self._sole_offset[k])

    # Orientation: R of the present estimate.
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, self.quat)
    rot = rot.reshape(3, 3)

    # Ground reaction of each foot from its ankle F/T (minus the foot's weight), in
    # the foot frame; its vertical component in the world.
    mg = self._foot_mass * GRAVITY
    fz = np.zeros(2)
    wrench = []
    for k, side in enumerate(SIDES):
        r_fw = rot @ rot_f[k]
        g_f = r_fw[2] * mg  # minus the foot's weight, foot frame: m g R^T e_z
        force = g_f - y[lay.force[side]]
        torque = np.cross(self._foot_com[k], g_f) - y[lay.torque[side]]
        fz[k] = r_fw[2] @ force
        wrench.append((force, torque, r_fw @ force))
    _contacts(self, fz)

    # Anchor: the loaded sole in contact.
    a = self.anchor
    b = 1 - a
    if self.contact[b] and (fz[b] > ANCHOR_LOAD_RATIO * fz[a] or not self.contact[a]):
        base_p = self.anchor_pos - rot @ sole_b[a]
        pose = rot @ rot_f[b]
        self.anchor_rot = level_rotation(pose)
        self.anchor_pos = base_p + rot @ sole_b[b]
        self.anchor_pos[2] = self.floor_z
        self.anchor = a = b

    # Mahony-type correction, body frame.
    omega_b = gyro - self.bias
    correction = np.zeros(3)
    if self.contact[a]:
        rot_kin = self.anchor_rot @ rot_f[a].T
        err = _skew_vee(rot.T @ rot_kin)
        correction += KP_KINEMATIC * err
        self.bias -= KI_KINEMATIC * err * dt
    else:
        norm = float(np.sqrt(accel @ accel))
        if norm > 1e-6:
            err = np.cross(accel / norm, rot[2])
            correction += KP_ACCEL * err
            self.bias -= KI_ACCEL * err * dt
    mujoco.mju_quatIntegrate(self.quat, omega_b + correction, dt)
    mujoco.mju_normalize4(self.quat)
    rot9 = np.empty(9)
    mujoco.mju_quat2Mat(rot9, self.quat)
    rot = rot9.reshape(3, 3)
    omega_w = rot @ omega_b

    # Base position and velocity from the anchor leg, fused with the accelerometer.
    lever = rot @ sole_b[a]
    base_p = self.anchor_pos - lever
    vj = pd.v[self._ankle_joint[a]]
    off = rot_f[a] @ self._sole_offset[a]
    v_sole_b = rot_f[a] @ vj.linear + np.cross(rot_f[a] @ vj.angular, off)
    v_kin = -(np.cross(omega_w, lever) + rot @ v_sole_b)
    acc = rot @ accel - self._g
    w = self._fusion
    self.vel = w * (self.vel + acc * dt) + (1.0 - w) * v_kin

    # CoP: each loaded sole's, on its plane, weighted by the vertical loads.
    num = np.zeros(2)
    ground = np.zeros(3)
    loaded = 0.0
    for k in range(2):
        force, torque, f_world = wrench[k]
        if force[2] > 1.0 and fz[k] > COP_MIN_LOAD:
            loaded += fz[k]
            ground += f_world
            h = -self._sole_offset[k][2]
            local = np.array((-(torque[1] + h * force[0]) / force[2],
                              (torque[0] - h * force[1]) / force[2], -h))  # fmt: skip
            ankle_b = sole_b[k] - rot_f[k] @ self._sole_offset[k]
            point = base_p + rot @ (ankle_b + rot_f[k] @ local)
            num += fz[k] * point[:2]
    cop = num / loaded if loaded > 1.0 else np.full(2, np.nan)

    # COM, COM velocity, DCM.
    arm = rot @ com_b
    com = base_p + arm
    com_vel = self.vel + np.cross(omega_w, arm) + rot @ vcom_b
    dcm = com[:2] + com_vel[:2] / self.omega
    d = self.latency
    if d > 0.0:
        # Newton: the COM accelerates by the sensed ground force (and gravity).
        acc = ground / self._mass - self._g
        com = com + com_vel * d + 0.5 * d * d * acc
        com_vel = com_vel + acc * d
        dcm = com[:2] + com_vel[:2] / self.omega

    q = q0.copy()
    q[0:3] = base_p
    q[3:6] = self.quat[1:4]
    q[6] = self.quat[0]
    v = v0.copy()
    v[0:3] = rot.T @ self.vel
    v[3:6] = omega_b
    return StateEstimate(
        t=t, q=q, v=v, com=com, com_vel=com_vel, dcm=dcm,
        contact=(self.contact[0], self.contact[1]), foot_fz=fz, cop=cop, anchor=SIDES[a],
    )  # fmt: skip


def _contacts(self: KinematicInertialEstimator, fz: np.ndarray) -> None:
    """Hysteresis and debouncing of each foot's contact on its vertical load."""
    for k in range(2):
        if self.contact[k]:
            self._count[k] = self._count[k] + 1 if fz[k] < CONTACT_OFF else 0
            if self._count[k] >= self._debounce[1]:
                self.contact[k], self._count[k] = False, 0
        else:
            self._count[k] = self._count[k] + 1 if fz[k] > CONTACT_ON else 0
            if self._count[k] >= self._debounce[0]:
                self.contact[k], self._count[k] = True, 0


def _skew_vee(m: np.ndarray) -> np.ndarray:
    """vee of the skew part of a 3x3 matrix: (m - m^T) / 2 as a vector."""
    return 0.5 * np.array((m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]))
