"""The plan re-made from an adapted footprint and step time (docs/stepping.md).

Pure numpy. Step k's next footprint becomes u and its end time t_td; the later steps
keep their durations. The footprints after u shift with it by a share that falls
linearly to zero at the last footprint, so that the robot still ends standing where
the plan ended; each shifted footprint is then kept inside the step limits from its
predecessor. The DCM reference of the whole plan is recomputed by the paper's backward
recursion (eq. 12, :class:`~biped_dcm.planner.DcmPlan`) from the new footprints and
step times, with the plan's own end DCM (moved with the last footprint, if it moved)
and initial COM.
"""

from __future__ import annotations

import math

import numpy as np

from biped_dcm.planner import DcmPlan
from biped_dcm.stepping.settings import LEG_SPAN, SteppingSpec


def lateral_side(footsteps: np.ndarray, k: int) -> float:
    """+1 when footprint k+1 lies to the left of footprint k (+y), else -1."""
    return 1.0 if footsteps[k + 1][1] > footsteps[k][1] else -1.0


def shifted_footprints(
    footsteps: np.ndarray, k: int, footprint: np.ndarray, spec: SteppingSpec
) -> np.ndarray:
    """The footprints ``(n, 2)`` [m] with footprint k+1 at ``footprint`` and the later ones
    shifted (module docstring); the ones up to k unchanged."""
    fp = np.array(footsteps, dtype=float)
    n = fp.shape[0]
    sides = [lateral_side(fp, j) for j in range(n - 1)]
    delta = np.asarray(footprint, dtype=float) - fp[k + 1]
    fp[k + 1] = footprint
    last = n - 1
    for j in range(k + 2, n):
        share = (last - j) / (last - (k + 1))
        fp[j] = fp[j] + share * delta
        prev, side = fp[j - 1], sides[j - 1]
        fp[j, 0] = min(
            max(fp[j, 0], prev[0] - spec.step_length_backward), prev[0] + spec.step_length_forward
        )
        gap = min(max(side * (fp[j, 1] - prev[1]), spec.width_min), spec.width_max)
        fp[j, 1] = prev[1] + side * gap
        # The swing onto footprint j starts at footprint j - 2: no longer than the legs span.
        before = fp[j - 2]
        reach = math.sqrt(max(LEG_SPAN**2 - (fp[j, 1] - before[1]) ** 2, 0.0))
        fp[j, 0] = min(max(fp[j, 0], before[0] - reach), before[0] + reach)
    return fp


def adapted_plan(
    plan: DcmPlan,
    k: int,
    footprint: np.ndarray,
    t_touchdown: float,
    spec: SteppingSpec,
) -> DcmPlan:
    """``plan`` with step k ending at ``t_touchdown`` [s] and footprint k+1 at
    ``footprint`` ``(2,)`` [m] (k + 1 < n), the rest as the module docstring says."""
    fp = shifted_footprints(plan.footsteps, k, footprint, spec)
    times = np.array(plan.step_times, dtype=float)
    times[k] = t_touchdown - plan.step_start(k)
    dcm_end = plan.dcm_end + (fp[-1] - plan.footsteps[-1])
    return DcmPlan(
        fp,
        plan.step_time,
        plan.omega,
        dcm_end=dcm_end,
        initial_com=plan.com_at_step_start[0],
        double_support=plan.double_support,
        step_times=times,
    )
