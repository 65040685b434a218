"""The estimate judged by the truth: estimated DCM, COM and tilt against MuJoCo's state."""

from __future__ import annotations

import math

import numpy as np


def _tilt_between_xyzw_wxyz(q_xyzw: np.ndarray, q_wxyz: np.ndarray) -> float:
    """Angle [rad] between the z axes of two orientations (x y z w and w x y z)."""
    x, y, z, w = (float(c) for c in q_xyzw)
    za = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    w, x, y, z = (float(c) for c in q_wxyz)
    zb = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    na = math.sqrt(sum(c * c for c in za))
    nb = math.sqrt(sum(c * c for c in zb))
    dot = sum(a * b for a, b in zip(za, zb, strict=True)) / (na * nb)
    return math.acos(max(-1.0, min(1.0, dot)))


class EstimateErrors:
    """Accumulates, tick by tick, the estimate's errors against the true state.

    Metrics (:meth:`metrics`): ``estimate_dcm_error_rms`` / ``_max`` [m] (horizontal
    DCM), ``estimate_com_error_rms`` [m] (3D COM), ``estimate_tilt_error_max`` [rad]
    (angle between the estimated and the true pelvis z axes). ``None`` before any tick.
    """

    def __init__(self) -> None:
        self.ticks = 0
        self._dcm_sq = 0.0
        self._dcm_max = 0.0
        self._com_sq = 0.0
        self._tilt_max = 0.0

    def update(
        self, dcm, com, quat_xyzw, true_dcm, true_com, true_quat_wxyz
    ) -> tuple[float, float, float]:
        """One tick: the estimate (DCM (2,), COM (3,), pelvis quaternion x y z w) and the
        truth (DCM, COM, MuJoCo's pelvis quaternion w x y z). Returns the tick's errors:
        DCM [m], COM [m], tilt [rad]."""
        ex, ey = float(dcm[0] - true_dcm[0]), float(dcm[1] - true_dcm[1])
        e2 = ex * ex + ey * ey
        self._dcm_sq += e2
        self._dcm_max = max(self._dcm_max, math.sqrt(e2))
        d = np.asarray(com, dtype=float) - np.asarray(true_com, dtype=float)
        c2 = float(d @ d)
        self._com_sq += c2
        if np.array_equal(
            np.asarray(quat_xyzw)[[3, 0, 1, 2]], np.asarray(true_quat_wxyz)
        ):  # the same orientation (ground truth): exactly no tilt error
            tilt = 0.0
        else:
            tilt = _tilt_between_xyzw_wxyz(quat_xyzw, true_quat_wxyz)
        self._tilt_max = max(self._tilt_max, tilt)
        self.ticks += 1
        return math.sqrt(e2), math.sqrt(c2), tilt

    def metrics(self) -> dict[str, float | None]:
        n = self.ticks
        if n == 0:
            return dict.fromkeys(
                ("estimate_dcm_error_rms", "estimate_dcm_error_max", "estimate_com_error_rms",
                 "estimate_tilt_error_max"))  # fmt: skip
        return {
            "estimate_dcm_error_rms": math.sqrt(self._dcm_sq / n),
            "estimate_dcm_error_max": self._dcm_max,
            "estimate_com_error_rms": math.sqrt(self._com_sq / n),
            "estimate_tilt_error_max": self._tilt_max,
        }
