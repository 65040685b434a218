"""DCM reference plan from footprints: backward recursion (12), in-step DCM (14), exact COM.

Pure numpy. Equation numbers refer to Dong et al. 2019 (docs/design.md#the-dcm-plan).

Timing. Step k (0-based, k = 0..n-1) spans [k T, (k+1) T] and is supported by
``footsteps[k]``; the plan ends at ``t_end = n T``.

Single support only (``double_support = 0``, the paper). The ZMP is constant on each
step and jumps to the next footprint at the step boundary (instantaneous exchange).
From the chosen end-of-plan DCM ``xi_end`` the DCM at the start of each step follows
backwards from eq. (12), ``xi_k = p_k + e^(-wT) (xi_{k+1} - p_k)``, and within a step
from eq. (14), ``xi(t) = p_k + e^(wt) (xi_k - p_k)``.

Double support (``double_support = D``, 0 < D < T; docs/design.md#double-support).
Every step k >= 1 BEGINS with a double-support phase [k T, k T + D] during which the
reference ZMP moves linearly from ``footsteps[k-1]`` to ``footsteps[k]``; single support
on ``footsteps[k]`` follows for the remaining T - D. Step 0 has no double support (the
robot starts standing on the first footprint's support point). The step boundaries and
the end-of-step DCM values keep their meaning: ``dcm_at_step_start[k]`` is the DCM at
t = k T, i.e. at the start of the ramp.

Segments. Either way the plan is a chain of segments with a piecewise-LINEAR ZMP
p(t) = p0 + s t (local time t in [0, L]; s = 0 on single-support segments), solved
exactly per segment from xi' = w (xi - p) and x' = w (xi - x), eq. (11):

- DCM forward:  xi(t) = p(t) + s/w + e^(wt) A,  A = xi0 - p0 - s/w;
- DCM backward: xi0 = p0 + s/w + e^(-wL) (xi(L) - p(L) - s/w)  (eq. (12) when s = 0);
- COM:          x(t) = p(t) + (A/2) e^(wt) + C e^(-wt),  C = x0 - p0 - A/2.

(Check: x' = s + (wA/2) e^(wt) - wC e^(-wt) = w (xi - x).) For s = 0 the COM formula is
x(t) = p + (x0 - p) e^(-wt) + (xi0 - p) sinh(wt). The DCM is recursed backwards
from ``xi_end`` over all segments; the COM is chained forwards from ``initial_com``
with the exact solution (not the paper's constant-DCM one-liner). The DCM and COM are
therefore continuous everywhere, and C1 at every segment boundary (xi' = w (xi - p)
and x' = w (xi - x) are continuous wherever p is); with D = 0 the DCM velocity jumps
where the ZMP does, exactly as in the paper.

Outside [0, t_end]. Before t = 0 every query returns the t = 0 values. After ``t_end``
the ZMP is held at ``xi_end`` (a jump unless ``xi_end`` is the last footprint,
the default), the DCM stays at ``xi_end`` and the COM converges to it
exponentially, x(t) = xi_end + (x(t_end) - xi_end) e^(-w (t - t_end)) (exact).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from biped_dcm.checks import finite_point, finite_scalar
from biped_dcm.errors import PlanError

PHASES = ("single", "double", "final")
"""Values of :attr:`PlanSample.phase`."""


@dataclass(frozen=True)
class PlanSample:
    """The plan's reference at one instant.

    Attributes:
        t: query time [s].
        step_index: 0-based step (clamped to [0, n-1]; n-1 after ``t_end``).
        phase: ``"single"``, ``"double"`` (ZMP ramp between two footprints) or
            ``"final"`` (after the last step).
        zmp: reference ZMP ``(2,)`` [m].
        zmp_vel: its time derivative ``(2,)`` [m/s].
        dcm: reference DCM ``(2,)`` [m].
        dcm_vel: its time derivative ``(2,)`` [m/s].
        com: reference COM ``(2,)`` [m].
        com_vel: ``(2,)`` [m/s], equal to w (dcm - com).
        com_acc: ``(2,)`` [m/s^2], equal to w^2 (com - zmp).
    """

    t: float
    step_index: int
    phase: str
    zmp: np.ndarray
    zmp_vel: np.ndarray
    dcm: np.ndarray
    dcm_vel: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray


@dataclass(frozen=True)
class PlanSegment:
    """One piece of the plan with a linear ZMP (see the module docstring).

    Attributes:
        t_start: start time [s].
        duration: length [s] (``inf`` for the final segment).
        step_index: the step this segment belongs to.
        phase: ``"single"``, ``"double"`` or ``"final"``.
        zmp_start: ZMP at the start ``(2,)`` [m].
        zmp_slope: ZMP velocity, constant on the segment ``(2,)`` [m/s].
        dcm_start: DCM at the start ``(2,)`` [m].
        com_start: COM at the start ``(2,)`` [m].
    """

    t_start: float
    duration: float
    step_index: int
    phase: str
    zmp_start: np.ndarray
    zmp_slope: np.ndarray
    dcm_start: np.ndarray
    com_start: np.ndarray


def _as_point(value: object, name: str) -> np.ndarray:
    """A finite (2,) float array, or PlanError."""
    return finite_point(value, name, (2,), "a horizontal point (x, y) [m]", PlanError)


def _as_scalar(value: object, name: str) -> float:
    """A finite float, or PlanError."""
    return finite_scalar(value, name, PlanError)


class DcmPlan:
    """DCM, ZMP and COM references for a sequence of footprints (eq. 12, 14, exact COM).

    Args:
        footsteps: support points p_1..p_n, ``(n, 2)`` [m], n >= 2.
        step_time: duration T of one step [s], > 0.
        omega: LIP natural frequency w [1/s], > 0.
        dcm_end: DCM at the end of the last step ``(2,)`` [m]; default the last
            footprint (the paper's choice).
        initial_com: COM at t = 0 ``(2,)`` [m]; default the first footprint.
        double_support: length D of the double-support ZMP ramp at the start of every
            step k >= 1 [s], 0 <= D < T; 0 is the paper's instantaneous exchange.
        step_times: optional per-step durations ``(n,)`` [s], each > D (a plan re-timed
            by step adjustment, :mod:`biped_dcm.stepping`); default every step T. Step k
            then spans [sum of the durations before it, that plus its own].
        double_supports: optional per-step double-support durations ``(n,)`` [s], each
            >= 0 and shorter than its step (a step adjustment that shortens the weight
            transfer onto an adapted footprint); default D for every step k >= 1. Entry
            0 is ignored: step 0 has none.

    Attributes:
        omega: w [1/s].
        footsteps: ``(n, 2)`` [m] (a read-only copy).
        step_time: T [s], the nominal step duration.
        double_support: D [s], the nominal one.
        double_supports: ``(n,)`` each step's own [s] (0 for step 0, else D unless given).
        n_steps: n.
        step_times: ``(n,)`` per-step durations [s] (all T unless given).
        t_end: their sum, n T when not re-timed [s].
        dcm_end: ``(2,)`` [m].
        dcm_at_step_start: ``(n+1, 2)`` [m], the DCM at t = k T for k = 0..n-1, then
            ``dcm_end`` (xi_1..xi_n, xi_end in the paper's 1-based notation).
        com_at_step_start: ``(n+1, 2)`` [m], the COM at t = k T for k = 0..n, the last
            row at ``t_end``.
        segments: the linear-ZMP segments, the last one the open-ended final segment.

    Raises:
        PlanError: fewer than two footprints, wrong shapes, non-finite values,
            ``step_time <= 0``, ``omega <= 0``, ``double_support`` outside [0, T).
    """

    def __init__(
        self,
        footsteps: np.ndarray,
        step_time: float,
        omega: float,
        dcm_end: np.ndarray | None = None,
        initial_com: np.ndarray | None = None,
        double_support: float = 0.0,
        step_times: np.ndarray | None = None,
        double_supports: np.ndarray | None = None,
    ) -> None:
        try:
            steps = np.array(footsteps, dtype=float)
        except (TypeError, ValueError) as exc:
            raise PlanError(f"footsteps must be an (n, 2) array [m], got {footsteps!r}") from exc
        if steps.ndim != 2 or steps.shape[1] != 2:
            raise PlanError(f"footsteps must have shape (n, 2) [m], got shape {steps.shape}")
        if steps.shape[0] < 2:
            raise PlanError(f"a plan needs at least two footprints, got {steps.shape[0]}")
        if not np.all(np.isfinite(steps)):
            raise PlanError("footsteps must be finite")
        T = _as_scalar(step_time, "step_time")
        if T <= 0.0:
            raise PlanError(f"step_time must be > 0 [s], got {T}")
        w = _as_scalar(omega, "omega")
        if w <= 0.0:
            raise PlanError(f"omega must be > 0 [1/s], got {w}")
        if w * T > 700.0:  # e^(wT) would overflow a double
            raise PlanError(f"omega * step_time = {w * T:g} is too large (e^(wT) overflows)")
        D = _as_scalar(double_support, "double_support")
        if not 0.0 <= D < T:
            raise PlanError(f"double_support must satisfy 0 <= D < step_time = {T} [s], got {D}")
        n = steps.shape[0]
        if double_supports is None:
            transfers = [D] * n
        else:
            transfers = [float(v) for v in np.asarray(double_supports, dtype=float).reshape(-1)]
            if len(transfers) != n or not all(math.isfinite(v) and 0.0 <= v for v in transfers):
                raise PlanError(
                    f"double_supports must be {n} finite durations >= 0 [s], "
                    f"got {double_supports!r}"
                )
        transfers[0] = 0.0  # step 0 starts standing on footprint 0: no double support
        if step_times is None:
            durations = [T] * n
            if not all(v < T for v in transfers):
                raise PlanError(
                    f"double_supports must each be < step_time = {T} [s], got {double_supports!r}"
                )
        else:
            durations = [float(v) for v in np.asarray(step_times, dtype=float).reshape(-1)]
            # each step longer than its double support (than D for every step, step 0's
            # included, unless given per step)
            floors = [D] * n if double_supports is None else transfers
            if len(durations) != n or not all(
                math.isfinite(v) and v > f for v, f in zip(durations, floors, strict=True)
            ):
                raise PlanError(
                    f"step_times must be {n} finite durations > their double supports "
                    f"({D} [s] unless given per step), got {step_times!r}"
                )
        xi_end = steps[-1].copy() if dcm_end is None else _as_point(dcm_end, "dcm_end")
        x_init = steps[0].copy() if initial_com is None else _as_point(initial_com, "initial_com")

        steps.setflags(write=False)
        xi_end.setflags(write=False)
        self.omega = w
        self.footsteps = steps
        self.step_time = T
        self.double_support = D
        self.double_supports = np.array(transfers)
        self.double_supports.setflags(write=False)
        self.n_steps = n
        self.step_times = np.array(durations)
        self.step_times.setflags(write=False)
        self.dcm_end = xi_end
        if step_times is None:
            starts = [k * T for k in range(n + 1)]  # exactly k T, as without re-timing
        else:
            starts = [0.0]
            for d in durations:
                starts.append(starts[-1] + d)
        self._step_starts = starts[:-1]
        self._step_ends = starts[1:]
        self.t_end = starts[-1]

        # Segment layout: (t_start, duration, step, phase, p0, slope).
        layout: list[tuple[float, float, int, str, np.ndarray, np.ndarray]] = []
        for k in range(n):
            t_k = self._step_starts[k]
            t_next = self._step_ends[k]
            d_k = transfers[k]
            if k >= 1 and d_k > 0.0:
                slope = (steps[k] - steps[k - 1]) / d_k
                layout.append((t_k, d_k, k, "double", steps[k - 1], slope))
                t_k = t_k + d_k
            layout.append((t_k, t_next - t_k, k, "single", steps[k], np.zeros(2)))

        # Backward DCM recursion (12), generalised to linear-ZMP segments.
        m = len(layout)
        xi_starts = [np.zeros(2)] * m
        xi_next = xi_end
        for i in range(m - 1, -1, -1):
            _, dur, _, _, p0, s = layout[i]
            off = p0 + s / w  # xi - (p(t) + s/w) is the purely divergent part
            xi_next = off + math.exp(-w * dur) * (xi_next - (off + s * dur))
            xi_starts[i] = xi_next

        # Forward exact COM chain.
        com_starts = [np.zeros(2)] * m
        x = x_init
        for i in range(m):
            _, dur, _, _, p0, s = layout[i]
            com_starts[i] = x
            A = xi_starts[i] - p0 - s / w
            C = x - p0 - 0.5 * A
            x = p0 + s * dur + 0.5 * A * math.exp(w * dur) + C * math.exp(-w * dur)
        x_end = x

        segments = [
            PlanSegment(t0, dur, k, ph, p0.copy(), s.copy(), xi_starts[i], com_starts[i])
            for i, (t0, dur, k, ph, p0, s) in enumerate(layout)
        ]
        segments.append(
            PlanSegment(self.t_end, math.inf, n - 1, "final", xi_end.copy(), np.zeros(2),
                        xi_end.copy(), x_end)
        )  # fmt: skip
        self.segments: tuple[PlanSegment, ...] = tuple(segments)

        first_of_step: dict[int, int] = {}
        for i, (_, _, k, _, _, _) in enumerate(layout):
            first_of_step.setdefault(k, i)
        dcm_rows = [xi_starts[first_of_step[k]] for k in range(n)]
        com_rows = [com_starts[first_of_step[k]] for k in range(n)]
        dcm_rows.append(xi_end)
        com_rows.append(x_end)
        self.dcm_at_step_start = np.array(dcm_rows)
        self.com_at_step_start = np.array(com_rows)
        self.dcm_at_step_start.setflags(write=False)
        self.com_at_step_start.setflags(write=False)
        assert self.dcm_at_step_start.shape == (n + 1, 2)

        # Per-segment float coefficients for the 1 kHz fast paths:
        # (t0, dur, final, p0x, p0y, sx, sy, Bx, By, Ax, Ay, Cx, Cy) with
        # zmp = p0 + s tau, dcm = B + s tau + A e^(w tau), com = p0 + s tau + A/2 e + C/e.
        self._seg_starts = [seg.t_start for seg in self.segments]
        coef = []
        for seg in self.segments:
            p0, s = seg.zmp_start, seg.zmp_slope
            B = p0 + s / w
            A = seg.dcm_start - B
            C = seg.com_start - p0 - 0.5 * A
            final = seg.phase == "final"
            if final:
                A = np.zeros(2)  # exactly: the DCM rests at xi_end
            coef.append(
                (seg.t_start, seg.duration, final, float(p0[0]), float(p0[1]), float(s[0]),
                 float(s[1]), float(B[0]), float(B[1]), float(A[0]), float(A[1]), float(C[0]),
                 float(C[1]))
            )  # fmt: skip
        self._coef = coef

    # ------------------------------------------------------------------ timing

    def step_start(self, k: int) -> float:
        """Start time of step k [s] (k T unless re-timed)."""
        return self._step_starts[k] if k < self.n_steps else self.t_end

    def step_end(self, k: int) -> float:
        """End time of step k [s] ((k+1) T unless re-timed)."""
        return self._step_ends[k]

    def step_index(self, t: float) -> int:
        """0-based step containing ``t``, clamped to [0, n-1] (n-1 also after ``t_end``).

        A step boundary t = k T belongs to step k.
        """
        return min(max(bisect_right(self._step_starts, t) - 1, 0), self.n_steps - 1)

    def time_to_step_end(self, t: float) -> float:
        """Time left in the current step [s], >= 0 (0 after ``t_end``, T before t = 0)."""
        if t >= self.t_end:
            return 0.0
        t = max(t, 0.0)
        return max(self.step_end(self.step_index(t)) - t, 0.0)

    def phase(self, t: float) -> str:
        """``"single"``, ``"double"`` or ``"final"`` at ``t`` (the t = 0 phase before 0)."""
        return self.segments[self._segment(t)].phase

    # -------------------------------------------------------------- references

    def _segment(self, t: float) -> int:
        return max(bisect_right(self._seg_starts, t) - 1, 0)

    def _local(self, t: float) -> tuple:
        """Segment coefficients and clamped local time."""
        c = self._coef[self._segment(t)]
        tau = t - c[0]
        if tau < 0.0:
            tau = 0.0
        elif tau > c[1]:
            tau = c[1]
        return c, tau

    def zmp(self, t: float) -> np.ndarray:
        """Reference ZMP at ``t``, ``(2,)`` [m]."""
        c, tau = self._local(t)
        return np.array((c[3] + c[5] * tau, c[4] + c[6] * tau))

    def dcm(self, t: float) -> np.ndarray:
        """Reference DCM at ``t``, ``(2,)`` [m] (eq. 14 and its linear-ZMP extension)."""
        c, tau = self._local(t)
        if c[2]:
            return np.array((c[7], c[8]))
        e = math.exp(self.omega * tau)
        return np.array((c[7] + c[5] * tau + c[9] * e, c[8] + c[6] * tau + c[10] * e))

    def com(self, t: float) -> np.ndarray:
        """Reference COM at ``t``, ``(2,)`` [m] (exact solution of x' = w (xi - x))."""
        c, tau = self._local(t)
        ei = math.exp(-self.omega * tau)
        if c[2]:
            return np.array((c[3] + c[11] * ei, c[4] + c[12] * ei))
        e = math.exp(self.omega * tau)
        ha = 0.5 * e
        return np.array(
            (
                c[3] + c[5] * tau + c[9] * ha + c[11] * ei,
                c[4] + c[6] * tau + c[10] * ha + c[12] * ei,
            )
        )

    def reference(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The loop's 1 kHz fast path: ``(dcm_x, dcm_y, zmp_x, zmp_y, com_x, com_y)`` [m]
        at ``t``, the same values as :meth:`sample`'s ``dcm``, ``zmp`` and ``com``
        (same operations in the same order), without building a :class:`PlanSample`."""
        c, tau = self._local(t)
        e = 0.0 if c[2] else math.exp(self.omega * tau)
        ei = math.exp(-self.omega * tau)
        st_x, st_y = c[5] * tau, c[6] * tau
        zx, zy = c[3] + st_x, c[4] + st_y
        return (
            c[7] + st_x + c[9] * e,
            c[8] + st_y + c[10] * e,
            zx,
            zy,
            zx + 0.5 * c[9] * e + c[11] * ei,
            zy + 0.5 * c[10] * e + c[12] * ei,
        )

    def sample(self, t: float) -> PlanSample:
        """Full reference (ZMP, DCM, COM and their derivatives) at ``t``."""
        i = self._segment(t)
        c, tau = self._local(t)
        w = self.omega
        p0 = np.array((c[3], c[4]))
        s = np.array((c[5], c[6]))
        B = np.array((c[7], c[8]))
        A = np.array((c[9], c[10]))
        C = np.array((c[11], c[12]))
        ei = math.exp(-w * tau)
        e = 0.0 if c[2] else math.exp(w * tau)
        zmp = p0 + s * tau
        dcm = B + s * tau + A * e
        com = zmp + 0.5 * A * e + C * ei
        held = t < 0.0  # before the plan: the t = 0 values, as documented
        return PlanSample(
            t=float(t),
            step_index=self.step_index(0.0 if held else t),
            phase=self.segments[i].phase,
            zmp=zmp,
            zmp_vel=s.copy(),
            dcm=dcm,
            dcm_vel=s + w * A * e,
            com=com,
            com_vel=s + 0.5 * w * A * e - w * C * ei,
            com_acc=w * w * (0.5 * A * e + C * ei),
        )
