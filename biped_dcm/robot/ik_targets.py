"""What the whole-body IK (:mod:`biped_dcm.robot.ik`) is asked and what it answers."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from biped_dcm.errors import IKInputError
from biped_dcm.gait import SIDES

__all__ = ["TARGETS", "IKResult", "IKTargets"]

_IDENTITY3 = np.eye(3)
_IDENTITY3.setflags(write=False)
#: Names of the four residuals (the ``target`` of an IKError), in residual-vector order.
TARGETS = ("base_rotation", "com", "swing_sole", "swing_sole_rotation")


@dataclass(frozen=True)
class IKTargets:
    """References for one IK solve, world frame.

    Attributes:
        stance: ``"left"`` or ``"right"``, the leg whose sole is fixed (limb 1).
        stance_sole: world pose of the stance sole (fixed on the ground).
        com: ``(3,)`` whole-body COM reference [m].
        swing_sole: world pose reference of the other sole (in double support: its
            fixed pose).
        base_rotation: ``(3, 3)`` trunk (pelvis) orientation to hold, default upright.

    Raises:
        IKInputError: unknown ``stance``, wrong shapes or non-finite values.
    """

    stance: str
    stance_sole: pin.SE3
    com: np.ndarray
    swing_sole: pin.SE3
    base_rotation: np.ndarray = field(default_factory=lambda: _IDENTITY3)

    def __post_init__(self) -> None:
        if self.stance not in SIDES:
            raise IKInputError(f"stance must be one of {SIDES}, got {self.stance!r}", "stance")
        com = np.asarray(self.com, dtype=float)
        if com.shape != (3,) or not math.isfinite(com.sum()):
            raise IKInputError(f"com must be a finite (3,) position [m], got {self.com!r}", "com")
        object.__setattr__(self, "com", com)
        if self.base_rotation is not _IDENTITY3:
            rot = np.asarray(self.base_rotation, dtype=float)
            if rot.shape != (3, 3) or not np.abs(rot @ rot.T - _IDENTITY3).max() < 1e-9:
                msg = f"base_rotation must be a (3, 3) rotation, got {rot!r}"
                raise IKInputError(msg, "base_rotation")
            object.__setattr__(self, "base_rotation", rot)
        for name in ("stance_sole", "swing_sole"):
            pose = getattr(self, name)
            if not isinstance(pose, pin.SE3) or not math.isfinite(pose.homogeneous.sum()):
                raise IKInputError(f"{name} must be a finite pin.SE3, got {pose!r}", name)


@dataclass(frozen=True)
class IKResult:
    """An IK solution: converged, or stopped within the solver's acceptance bounds.

    Attributes:
        q: ``(19,)`` Pinocchio configuration: the base pose that the stance leg's forward
            kinematics implies (quaternion x y z w), then the joints.
        iterations: updates applied (0 if the initial guess already met the tolerances).
        com_error: ``|c - c_ref|`` [m].
        swing_position_error: ``|r2 - r2_ref|`` [m].
        swing_rotation_error: ``|log(R2_ref R2^T)|`` [rad].
        base_rotation_error: ``|log(R_o,ref R_o^T)|`` [rad].
        history: norm of the 12-vector residual ``[e_o, dc, dx2]`` (mixed rad and m) at
            the initial guess and after each update: ``iterations + 1`` values, strictly
            decreasing.
        converged: every residual within its tolerance; False: the iteration stopped
            (its limit, or no more decrease) with every residual within the acceptance
            bounds (:class:`~biped_dcm.robot.ik.WholeBodyIK`'s ``accept_tolerance``).
    """

    q: np.ndarray
    iterations: int
    com_error: float
    swing_position_error: float
    swing_rotation_error: float
    base_rotation_error: float
    history: tuple[float, ...]
    converged: bool = True
