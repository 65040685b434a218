"""The estimate judged by the truth: estimated DCM, COM and tilt against MuJoCo's state."""

from __future__ import annotations

import math

import numpy as np


def z_axes_xyzw(quat: np.ndarray) -> np.ndarray:
    """The z axes ``(k, 3)`` of the rotations ``quat`` ``(k, 4)``, x y z w (unnormalised:
    the columns of the rotation matrix times the quaternion's squared norm)."""
    x, y, z, w = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    return np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), axis=1)


def tilt_errors(quat_xyzw: np.ndarray, true_wxyz: np.ndarray) -> np.ndarray:
    """Angle ``(k,)`` [rad] between the z axes of ``quat_xyzw`` ``(k, 4)`` (x y z w) and
    ``true_wxyz`` ``(k, 4)`` (w x y z); exactly 0 where the two are the same quaternion."""
    true_xyzw = true_wxyz[:, [1, 2, 3, 0]]
    za, zb = z_axes_xyzw(quat_xyzw), z_axes_xyzw(true_xyzw)
    dot = np.sum(za * zb, axis=1) / np.sqrt(np.sum(za * za, axis=1) * np.sum(zb * zb, axis=1))
    tilt = np.arccos(np.clip(dot, -1.0, 1.0))
    tilt[np.all(quat_xyzw == true_xyzw, axis=1)] = 0.0  # the ground truth: no error at all
    return tilt


class EstimateErrors:
    """Collects, block of ticks by block, the estimate's errors against the true state.

    Metrics (:meth:`metrics`): ``estimate_dcm_error_rms`` / ``_max`` [m] (horizontal
    DCM), ``estimate_com_error_rms`` [m] (3D COM), ``estimate_tilt_error_max`` [rad]
    (angle between the estimated and the true pelvis z axes). ``None`` before any tick.
    They are reduced over all the ticks at once, so they do not depend on how the ticks
    came in blocks (a run recorded or not gives the same bits).
    """

    def __init__(self) -> None:
        self._blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    @property
    def ticks(self) -> int:
        """Ticks added so far."""
        return sum(len(b[0]) for b in self._blocks)

    def add(
        self, dcm, com, quat_xyzw, true_dcm, true_com, true_quat_wxyz
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``k`` ticks: the estimate (DCM ``(k, 2)``, COM ``(k, 3)``, pelvis quaternion
        x y z w ``(k, 4)``) and the truth (DCM, COM, MuJoCo's pelvis quaternion w x y z,
        normalised). Returns the ticks' errors ``(k,)`` each: DCM [m], COM [m], tilt [rad]."""
        e_dcm = np.linalg.norm(np.asarray(dcm, float) - np.asarray(true_dcm, float), axis=1)
        e_com = np.linalg.norm(np.asarray(com, float) - np.asarray(true_com, float), axis=1)
        tilt = tilt_errors(np.asarray(quat_xyzw, float), np.asarray(true_quat_wxyz, float))
        self._blocks.append((e_dcm, e_com, tilt))
        return e_dcm, e_com, tilt

    def metrics(self) -> dict[str, float | None]:
        if self.ticks == 0:
            return dict.fromkeys(
                ("estimate_dcm_error_rms", "estimate_dcm_error_max", "estimate_com_error_rms",
                 "estimate_tilt_error_max"))  # fmt: skip
        e_dcm, e_com, tilt = (np.concatenate(parts) for parts in zip(*self._blocks, strict=True))
        n = len(e_dcm)
        # math.fsum: exactly rounded, so the same bits whatever the arrays' alignment
        return {
            "estimate_dcm_error_rms": math.sqrt(math.fsum((e_dcm * e_dcm).tolist()) / n),
            "estimate_dcm_error_max": float(e_dcm.max()),
            "estimate_com_error_rms": math.sqrt(math.fsum((e_com * e_com).tolist()) / n),
            "estimate_tilt_error_max": float(tilt.max()),
        }
