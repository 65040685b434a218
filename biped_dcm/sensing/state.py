"""What a state estimator gives (:class:`StateEstimate`), the interface an offline
estimator has (:class:`Estimator`: replayed sensor frames, :mod:`biped_dcm.sensing.offline`),
the perfect-information estimator to compare with (:class:`GroundTruthEstimator`), and
the tilt of an orientation.

The loop's estimators (:mod:`biped_dcm.backends.mujoco_estimate`) wrap these behind the
robot tick's own interface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
import pinocchio as pin

from biped_dcm.robot.model import SIDES, RobotModel, StateConverter


@dataclass
class StateEstimate:
    """The robot's state as an estimator sees it, at time ``t``.

    Attributes:
        t: time [s].
        q: (19,) configuration in Pinocchio's convention (base position, quaternion
            x y z w, joints), the estimated base.
        v: (18,) velocity in Pinocchio's convention (base linear velocity in the pelvis
            frame, angular velocity in the pelvis frame, joints).
        com, com_vel: whole-body COM (3,) [m] and velocity (3,) [m/s], world frame.
        dcm: (2,) horizontal DCM ``com + com_vel / omega`` [m].
        contact: per side (:data:`SIDES` order) whether the foot is in contact.
        foot_fz: (2,) vertical ground reaction per foot [N].
        cop: (2,) centre of pressure [m]; NaN when no foot is loaded.
        anchor: the side the base is anchored to (``None``: not anchored).
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    dcm: np.ndarray
    contact: tuple[bool, bool]
    foot_fz: np.ndarray
    cop: np.ndarray
    anchor: str | None = None

    @property
    def base_rotation(self) -> np.ndarray:
        """Pelvis orientation (3, 3), world frame."""
        x, y, z, w = self.q[3:7]
        return pin.Quaternion(w, x, y, z).toRotationMatrix()

    @property
    def tilt(self) -> float:
        """Angle between the pelvis z axis and the vertical [rad]."""
        return tilt_of_quat_xyzw(self.q[3:7])


def tilt_of_quat_xyzw(quat: np.ndarray) -> float:
    """Angle [rad] between the z axis of the rotation ``quat`` (x y z w) and the vertical."""
    x, y, z, w = (float(c) for c in quat)
    n = x * x + y * y + z * z + w * w
    r22 = 1.0 - 2.0 * (x * x + y * y) / n
    return math.acos(max(-1.0, min(1.0, r22)))


def tilt_between(quat_a: np.ndarray, quat_b: np.ndarray) -> float:
    """Angle [rad] between the z axes of two rotations (quaternions x y z w)."""
    za = pin.Quaternion(quat_a[3], *quat_a[:3]).toRotationMatrix()[:, 2]
    zb = pin.Quaternion(quat_b[3], *quat_b[:3]).toRotationMatrix()[:, 2]
    return math.acos(max(-1.0, min(1.0, float(za @ zb))))


class Estimator(Protocol):
    """What the robot backend asks of a state estimator."""

    name: str

    def reset(self, data: mujoco.MjData) -> None:
        """Start from ``data``'s state (the robot standing still where it was placed)."""

    def update(self, t: float, data: mujoco.MjData) -> StateEstimate:
        """The estimate at time ``t`` from this tick's ``data`` (what it may read)."""


class GroundTruthEstimator:
    """MuJoCo's true state (the sole contacts from the simulator's contact list)."""

    name = "ground_truth"

    def __init__(self, robot: RobotModel, model: mujoco.MjModel, omega: float) -> None:
        self.robot = robot
        self.model = model
        self.omega = omega
        self._to_pin = StateConverter(robot)
        self._pelvis = model.body("pelvis").id
        self._sole_geom = [model.geom(f"{s}_sole_box").id for s in SIDES]
        self.foot_fz = np.zeros(2)
        self.cop = np.full(2, np.nan)

    def reset(self, data: mujoco.MjData) -> None:
        pass

    def set_contact_forces(self, foot_fz: np.ndarray, cop: np.ndarray) -> None:
        """The per-foot loads and CoP MuJoCo's contacts gave (read after the step)."""
        self.foot_fz = np.asarray(foot_fz, dtype=float).copy()
        self.cop = np.asarray(cop, dtype=float).copy()

    def update(self, t: float, data: mujoco.MjData) -> StateEstimate:
        mujoco.mj_subtreeVel(self.model, data)
        com = data.subtree_com[self._pelvis].copy()
        vel = data.subtree_linvel[self._pelvis].copy()
        q, v = self._to_pin(data.qpos, data.qvel)
        touching = [False, False]
        geom1, geom2 = data.contact.geom1.tolist(), data.contact.geom2.tolist()
        for k, g in enumerate(self._sole_geom):
            touching[k] = g in geom1 or g in geom2
        return StateEstimate(
            t=t, q=q.copy(), v=v.copy(), com=com, com_vel=vel,
            dcm=com[:2] + vel[:2] / self.omega, contact=(touching[0], touching[1]),
            foot_fz=self.foot_fz.copy(), cop=self.cop.copy(),
        )  # fmt: skip
