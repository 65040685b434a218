"""The plan re-made from an adapted footprint and step time (docs/stepping.md).

Pure numpy. Step k's next footprint becomes u and its end time t_td (with the two-step
horizon, footprint k+2 becomes the adapter's u2, and "after u" below reads "after
u2"); the later steps keep their durations. The footprints after u shift with it by
a share that falls linearly to zero at the last footprint, so that the robot still
ends standing where the plan ended; each shifted footprint is then kept inside the
step limits from its predecessor, and the one after u no further ahead of u than the
plan's own step there (shifted less than u, it would otherwise make a longer stride
than planned while the COM is still where the push left it). The DCM reference of the whole plan is
recomputed by the paper's backward recursion (eq. 12,
:class:`~biped_dcm.planner.DcmPlan`) from the new footprints and step times, with the
plan's own end DCM (moved with the last footprint, if it moved) and initial COM.
"""

from __future__ import annotations

import math

import numpy as np

from biped_dcm.planner import DcmPlan
from biped_dcm.stepping.settings import LEG_SPAN, SteppingSpec

#: The walking direction when the footprints give none (stepping in place) [world].
WORLD_FORWARD = np.array([1.0, 0.0])


def heading(footsteps: np.ndarray, k: int) -> np.ndarray:
    """The walking direction ``(2,)`` (unit, world frame) of step k: that of the swing
    onto footprint k+1, from footprint k-1 (for k = 0: the stride from footprint 0 to
    footprint 2), or +x when the footprints do not move."""
    fp = np.asarray(footsteps, dtype=float)
    if k >= 1:
        stride = fp[k + 1] - fp[k - 1]
    elif fp.shape[0] > 2:
        stride = fp[2] - fp[0]
    else:
        stride = fp[1] - fp[0]
    length = math.hypot(stride[0], stride[1])
    return stride / length if length > 1e-9 else WORLD_FORWARD


def lateral_side(footsteps: np.ndarray, k: int) -> float:
    """+1 when footprint k+1 lies to the left of footprint k (of the walking direction
    of step k), else -1."""
    h = heading(footsteps, k)
    d = np.asarray(footsteps[k + 1], dtype=float) - np.asarray(footsteps[k], dtype=float)
    return 1.0 if h[0] * d[1] - h[1] * d[0] > 0.0 else -1.0


def shifted_footprints(
    footsteps: np.ndarray,
    k: int,
    footprint: np.ndarray,
    spec: SteppingSpec,
    nominal: np.ndarray | None = None,
    footprint_next: np.ndarray | None = None,
) -> np.ndarray:
    """The footprints ``(n, 2)`` [m] with footprint k+1 at ``footprint`` and the later ones
    shifted (module docstring); the ones up to k unchanged. The step limits are in each
    step's walking frame, from the ``nominal`` footprints (the scenario's plan; by
    default ``footsteps``). With ``footprint_next`` (the two-step horizon's u2, k + 2 <
    n), footprint k+2 is put there (kept inside the same limits) and the ones after it
    shift with it instead."""
    fp = np.array(footsteps, dtype=float)
    n = fp.shape[0]
    ref = fp.copy() if nominal is None else np.asarray(nominal, dtype=float)
    sides = [lateral_side(ref, j) for j in range(n - 1)]
    # Each step's walking frame: rows heading and left of it.
    frames = [np.array([h, [-h[1], h[0]]]) for h in (heading(ref, j) for j in range(n - 1))]
    delta = np.asarray(footprint, dtype=float) - fp[k + 1]
    fp[k + 1] = footprint
    anchor = k + 1  # the last footprint the adapter placed
    if footprint_next is not None and k + 2 < n:
        delta = np.asarray(footprint_next, dtype=float) - fp[k + 2]
        anchor = k + 2
    last = n - 1
    for j in range(k + 2, n):
        rot = frames[j - 1]
        if j == anchor:
            target = np.asarray(footprint_next, dtype=float)
        else:
            target = fp[j] + (last - j) / (last - anchor) * delta
        # In step j-1's walking frame (x ahead, y to the left; exact for +x).
        here, prev, before = rot @ target, rot @ fp[j - 1], rot @ fp[j - 2]
        side = sides[j - 1]
        ahead = spec.step_length_forward
        if j == k + 2:
            # The step right after the adapted one (the COM still where the push left
            # it): no longer ahead than the plan's own step there.
            ahead = min(ahead, max(float((rot @ (ref[j] - ref[j - 1]))[0]), 0.0))
        here[0] = min(max(here[0], prev[0] - spec.step_length_backward), prev[0] + ahead)
        gap = min(max(side * (here[1] - prev[1]), spec.width_min), spec.width_max)
        here[1] = prev[1] + side * gap
        # The swing onto footprint j starts at footprint j - 2: no longer than the legs span.
        reach = math.sqrt(max(LEG_SPAN**2 - (here[1] - before[1]) ** 2, 0.0))
        here[0] = min(max(here[0], before[0] - reach), before[0] + reach)
        fp[j] = rot.T @ here
    return fp


def adapted_plan(
    plan: DcmPlan,
    k: int,
    footprint: np.ndarray,
    t_touchdown: float,
    spec: SteppingSpec,
    nominal: np.ndarray | None = None,
    footprint_next: np.ndarray | None = None,
    double_support: float | None = None,
) -> DcmPlan:
    """``plan`` with step k ending at ``t_touchdown`` [s] and footprint k+1 at
    ``footprint`` ``(2,)`` [m] (k + 1 < n), footprint k+2 at ``footprint_next`` if
    given, the rest as the module docstring says (``nominal``: the footprints giving
    the walking directions, see :func:`shifted_footprints`)."""
    fp = shifted_footprints(plan.footsteps, k, footprint, spec, nominal, footprint_next)
    times = np.array(plan.step_times, dtype=float)
    times[k] = t_touchdown - plan.step_start(k)
    dcm_end = plan.dcm_end + (fp[-1] - plan.footsteps[-1])
    transfers = np.array(plan.double_supports, dtype=float)
    if double_support is not None:
        transfers[k + 1] = double_support
    return _plan_like(plan, fp, dcm_end, times, transfers)


def with_double_support(plan: DcmPlan, k: int, double_support: float) -> DcmPlan:
    """``plan`` with step k's double support ``double_support`` [s] (its footprints,
    times and end unchanged)."""
    transfers = np.array(plan.double_supports, dtype=float)
    transfers[k] = double_support
    return _plan_like(plan, plan.footsteps, plan.dcm_end, plan.step_times, transfers)


def _plan_like(plan, fp, dcm_end, times, transfers) -> DcmPlan:
    return DcmPlan(
        fp,
        plan.step_time,
        plan.omega,
        dcm_end=dcm_end,
        initial_com=plan.com_at_step_start[0],
        double_support=plan.double_support,
        step_times=times,
        double_supports=transfers,
    )
