"""The robot run's own metrics, accumulated tick by tick (the judge's physical ones are in
:mod:`biped_dcm.backends.mujoco_judge`)."""

from __future__ import annotations

import math

import numpy as np

from biped_dcm.robot.ik import IKResult


class RunMetrics:
    """Sums and maxima over the run's ticks (the weight shift before t = 0 is not part).

    - ``zmp_cop_rms``: RMS distance, over single-support ticks with a measured CoP, of
      the CoP the tick realised from the CoP the joint level asked of the feet;
    - ``lip_zmp_cop_rms``: the same from the commanded (LIP) ZMP;
    - ``ik_residual_max``, ``ik_iterations_max``: the IK's worst COM / swing residual
      [m] and its most iterations in one tick;
    - ``ik_unconverged_ticks``: ticks whose IK stopped short of its tolerances but within
      its acceptance bounds (:data:`biped_dcm.backends.mujoco.IK_ACCEPT`), its last
      iterate used;
    - ``touchdown_error_max``: the largest horizontal distance of a landing from its
      planned footprint [m] (from the support phase's touch-downs);
    - ``time_per_tick_us``: the mean wall time of the backend's stages (the state
      estimator's update in ``observe``; the IK, the joint level and MuJoCo's step in
      ``advance``).
    """

    STAGES = ("estimate", "ik", "wbc", "mujoco")

    def __init__(self) -> None:
        self._sq_err = 0.0
        self._sq_lip = 0.0
        self._ticks = 0
        self.ik_residual_max = 0.0
        self.ik_iterations_max = 0
        self.ik_unconverged_ticks = 0
        self.timing = dict.fromkeys(self.STAGES, 0.0)

    def ik(self, res: IKResult) -> None:
        """Count one IK solve."""
        self.ik_residual_max = max(self.ik_residual_max, res.com_error, res.swing_position_error)
        self.ik_iterations_max = max(self.ik_iterations_max, res.iterations)
        if not res.converged:
            self.ik_unconverged_ticks += 1

    def cop(self, stance: tuple[str, ...], cop: np.ndarray, feet: np.ndarray, zmp) -> None:
        """Count one tick's realised ``cop`` against the CoP asked of the ``feet`` and the
        commanded ``zmp`` (single support, CoP measured, only)."""
        if len(stance) == 1 and not math.isnan(cop[0]):
            c, f = cop.tolist(), feet.tolist()
            ex, ey = c[0] - f[0], c[1] - f[1]
            self._sq_err += ex * ex + ey * ey
            ex, ey = c[0] - float(zmp[0]), c[1] - float(zmp[1])
            self._sq_lip += ex * ex + ey * ey
            self._ticks += 1

    def time_estimate(self, seconds: float) -> None:
        """Add one tick's estimator update time [s]."""
        self.timing["estimate"] += seconds

    def time(self, ik: float, wbc: float, mujoco: float) -> None:
        """Add one tick's stage times [s]."""
        tm = self.timing
        tm["ik"] += ik
        tm["wbc"] += wbc
        tm["mujoco"] += mujoco

    def result(self, touchdowns: list[tuple]) -> dict:
        """The metrics (all but the stage times)."""
        k = self._ticks
        return {
            "zmp_cop_rms": math.sqrt(self._sq_err / k) if k else None,
            "lip_zmp_cop_rms": math.sqrt(self._sq_lip / k) if k else None,
            "touchdown_error_max": max(
                (float(np.linalg.norm(p[:2] - planned)) for *_, p, planned in touchdowns),
                default=None,
            ),
            "ik_residual_max": self.ik_residual_max,
            "ik_iterations_max": self.ik_iterations_max,
            "ik_unconverged_ticks": self.ik_unconverged_ticks,
        }

    def time_per_tick_us(self, ticks: int) -> dict[str, float]:
        """The mean wall time of each stage over ``ticks`` ticks [us]."""
        n = max(ticks, 1)
        return {key: 1e6 * v / n for key, v in self.timing.items()}
