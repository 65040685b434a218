"""The step adapter: next footprint, time left in the step and DCM offset at touch-down
from the measured DCM, in one small QP (after Khadiv et al. 2017's step timing
adaptation; docs/stepping.md).

Pure numpy and quadprog. Holding the CoP at c for the rest of the step, the LIP DCM
obeys xi(T) = c + e^(w T_left) (xi - c) (eq. 11 of Dong et al. integrated, the ZMP
constant). With tau = e^(w T_left) the touch-down condition

    u + b = c + tau (xi - c)                                          (1)

is linear in the next footprint u (2,), tau and the DCM offset b (2,) at touch-down.
The offset the adapter judges is the one at the end of the double support after the
touch-down (length D, the CoP moving linearly from c onto u): integrating over that
ramp,

    b = xi(T + D) - u = E tau (xi - c) + gamma (c - u),
    E = e^(w D), gamma = (E - 1) / (w D)                              (2)

(:meth:`StepAdapter.offset_map`; E = gamma = 1, b = xi(T) - u, without a double
support), against the plan's own offset at that moment. The adapter minimises

    J = w_u |u - u_nom|^2 + w_t (tau - tau_nom)^2 + w_b |b - b_nom|^2

subject to (2) and to the leg's limits: u in the step box (length forward / backward
along the walking direction, width min / max across it to the swing side of the stance
foot), tau in [e^(w T_lo), e^(w T_hi)]
(the shortest swing, the freeze at its end, and never longer than planned), and the
swing sole's speed: |u_i - s_i| <= v_max T_h per axis (of the walking frame), s the
sole's position now and T_h the time left for its horizontal motion, linear in T_left
on each time piece below (:meth:`StepAdapter.horizontal_time`), and the swing leg's
reach ahead of the COM at the touch-down (where the measured COM x0 is given): with
the CoP held at c the COM then is x(T) = c + e tau / 2 + k / tau, e = xi - c,
k = x0 - c - e / 2, and along the walking direction h

    h.u <= reach_ahead + h.x(T)                                       (3)

whose 1/tau term is replaced, on each interval of tau below, by a line below it (its
chord where h.k < 0 makes it concave, its tangent at the middle where it is convex), so
that (3) as imposed is never looser than the true one.
With T_left = ln(tau)/w that bound is concave in tau; the adapter uses its chord,
which lies below it, so the linear bound it imposes is never looser than the true one.
To keep the chord close, the range of T_left is cut into :data:`TIME_PIECES` equal
intervals, one QP is solved with tau restricted to each, and the cheapest answer wins.
b is eliminated with (2): each QP has three variables (u_x, u_y, tau), box, four
speed rows and the reach row, solved by quadprog (microseconds).

Two steps ahead (``[stepping] horizon = 2``, where the plan has a step after the next,
:class:`SecondStep`). The footprint after next u2 (2,) joins the variables. Over the
next step (duration T2, double support D: the ZMP ramps from the stance footprint p to
u, then rests on u) the DCM at its end is xi2 = A xi(T) + B u + (1 - A - B) p
(:meth:`StepAdapter.second_step_map`, A = e^(w T2)), linear for the fixed T2, and
b2 = E (xi2 - u) + gamma (u - u2), the offset at the end of the double support after
u2's touch-down, by (2). The cost gains w_u2 |u2 - u2_nom|^2 + w_b2 |b2 - b2_nom|^2 / A^2 (the
end offset referred back to the touch-down, so that w_b2 weighs the same kind of
error as w_b); u2 lies in the step box from u on the other side (never under or
across it), no further ahead of u than the plan's step there, and within the legs'
span from p (an inscribed polygon). Five variables, the same four pieces of the time
range; where the two-step limits cannot all hold, the one-step QP decides.

How often it runs. The loop calls it every ``[stepping] period`` (10 ms by default),
not every tick: the measured DCM changes little in 10 ms outside a push (under a
push the decision follows it within a period), while one decision (four quadprog
solves from Python) costs some 150 us (twice that over two steps) and the re-plan it
may bring (the backward recursion over all footprints) some 300 us. At 10 ms that is
at most ~45 us a tick while the feet are stepping out of a push, and ~3 us a tick
averaged over a run with one push (scripts/bench.py); outside pushes only the ankle
check of
:mod:`~biped_dcm.stepping.stage` runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import quadprog

from biped_dcm.stepping.replan import WORLD_FORWARD
from biped_dcm.stepping.settings import LEG_SPAN, SteppingSpec
from biped_dcm.swing import RETARGET_MIN_SHARE

#: The time left is split into this many equal intervals, one QP on each (the speed
#: bound's chord is then close to the curve), and the cheapest answer taken.
TIME_PIECES = 4
#: The legs' span from the stance footprint to the footprint after next is imposed as
#: this regular polygon inscribed in its circle (a vertex along the walking direction).
SPAN_SIDES = 16


@dataclass(frozen=True)
class StepProblem:
    """One decision's data, world frame, horizontal [m] unless said.

    Attributes:
        stance: stance footprint ``(2,)``.
        side: +1 when the swing foot lands to the left (+y) of the stance foot, -1 right.
        dcm: measured DCM ``(2,)``.
        cop: CoP the adapter assumes held for the rest of the step ``(2,)`` (c of (1)).
        swing: swing sole's position now ``(2,)``.
        footprint_nominal: u_nom ``(2,)``.
        offset_nominal: b_nom ``(2,)``, the plan's DCM at the end of the double support
            after the touch-down minus u_nom (at the touch-down without one).
        time_nominal: T_left the plan gives [s] (tau_nom = e^(w T_left)).
        time_min: shortest T_left allowed [s]; time_max: longest [s].
        heading: the walking direction ``(2,)``, unit: the step box's length is along
            it, its width across (+x by default).
        second: the step after the next, for the two-step horizon, or None.
        double_support: D [s] of the double support after each touch-down (the offsets
            are judged at its end, (2)); 0: none.
        com: the measured horizontal COM ``(2,)`` (x0 of (3)), or None: no reach row.
        swing_elapsed: time since the swing's lift-off [s].
        horizontal_fraction: the share of the (re-timed) swing in which the sole moves
            horizontally (:class:`~biped_dcm.swing.RetargetedSwing`); with the time
            since lift-off it gives the time the speed bound allows for the horizontal
            motion (:meth:`StepAdapter.horizontal_time`); 1: all of the time left.
    """

    stance: np.ndarray
    side: float
    dcm: np.ndarray
    cop: np.ndarray
    swing: np.ndarray
    footprint_nominal: np.ndarray
    offset_nominal: np.ndarray
    time_nominal: float
    time_min: float
    time_max: float
    heading: np.ndarray = field(default_factory=lambda: WORLD_FORWARD.copy())
    second: SecondStep | None = None
    double_support: float = 0.0
    com: np.ndarray | None = None
    swing_elapsed: float = 0.0
    horizontal_fraction: float = 1.0


@dataclass(frozen=True)
class SecondStep:
    """The step after the adapted one, for the two-step horizon (module docstring).

    Attributes:
        footprint_nominal: u2_nom ``(2,)``, the plan's footprint after next.
        offset_nominal: b2_nom ``(2,)``, the plan's DCM at the end of the double support
            after the next step (at its end without one) minus u2_nom.
        duration: the next step's duration T2 [s] (double support included).
        double_support: its double support D [s] (the ZMP ramps from the stance
            footprint to u1 over it, as in the plan), 0 <= D < T2.
        stance: the stance footprint now ``(2,)`` (the ramp's start, and where the
            swing onto u2 starts: |u2 - stance| within the legs' span).
        side: +1 when u2 lies to the left of u1 (of ``heading``), -1 right.
        heading: the next step's walking direction ``(2,)``, unit.
        ahead: the longest step of u2 ahead of u1 [m] (the stride bound).
    """

    footprint_nominal: np.ndarray
    offset_nominal: np.ndarray
    duration: float
    double_support: float
    stance: np.ndarray
    side: float
    heading: np.ndarray
    ahead: float


@dataclass(frozen=True)
class StepDecision:
    """The adapter's answer.

    Attributes:
        footprint: next footprint u ``(2,)`` [m].
        time_left: T_left [s], = ln(tau) / w.
        tau: e^(w T_left).
        offset: DCM offset b = xi(T) - u at touch-down predicted by (1) ``(2,)`` [m].
        footprint_next: the footprint after next u2 ``(2,)`` [m] (two-step horizon),
            or None (one step).
        offset_next: the predicted DCM at the end of the next step minus u2 ``(2,)``,
            or None.
        cost: J of the module docstring at the answer (with the two-step terms over two
            steps), the same units whatever the problem's double support, so that
            decisions on two double supports can be compared.
    """

    footprint: np.ndarray
    time_left: float
    tau: float
    offset: np.ndarray
    footprint_next: np.ndarray | None = None
    offset_next: np.ndarray | None = None
    cost: float = math.nan


class StepAdapter:
    """Solves the QP of the module docstring.

    Args:
        spec: the ``[stepping]`` settings (limits and weights).
        omega: LIP natural frequency w [1/s].
    """

    def __init__(self, spec: SteppingSpec, omega: float) -> None:
        self.spec = spec
        self.omega = float(omega)

    @staticmethod
    def frame(heading: np.ndarray) -> np.ndarray:
        """``(2, 2)``: rows the walking direction and the direction to its left."""
        h = np.asarray(heading, dtype=float)
        return np.array([h, [-h[1], h[0]]])

    def box(
        self, stance: np.ndarray, side: float, heading: np.ndarray = WORLD_FORWARD
    ) -> tuple[np.ndarray, np.ndarray]:
        """The step box ``(low (2,), high (2,))`` [m] around the stance footprint, in the
        walking frame (:meth:`frame`: along ``heading``, to its left); the world frame
        for the default +x."""
        s = self.spec
        st = self.frame(heading) @ np.asarray(stance, dtype=float)
        if side > 0.0:
            y = (st[1] + s.width_min, st[1] + s.width_max)
        else:
            y = (st[1] - s.width_max, st[1] - s.width_min)
        low = np.array([st[0] - s.step_length_backward, y[0]])
        high = np.array([st[0] + s.step_length_forward, y[1]])
        return low, high

    def offset_map(self, double_support: float) -> tuple[float, float]:
        """``(E, gamma)`` of (2): the DCM offset at the end of a double support of
        ``double_support`` [s] after a touch-down, b = E (xi(T) - c) + gamma (c - u), the
        CoP moving linearly from c onto u over it; ``(1, 1)`` without one (b = xi(T) - u,
        (1))."""
        w, d = self.omega, float(double_support)
        if d <= 0.0:
            return 1.0, 1.0
        return math.exp(w * d), math.expm1(w * d) / (w * d)

    def capture_point(self, p: StepProblem, tau: float) -> np.ndarray:
        """The footprint ``(2,)`` that gives the nominal offset with the touch-down at
        ``tau`` (where the recording's capture line runs)."""
        grow, gamma = self.offset_map(p.double_support)
        c = np.asarray(p.cop, dtype=float)
        e = np.asarray(p.dcm, dtype=float) - c
        return c + (grow * tau * e - np.asarray(p.offset_nominal, dtype=float)) / gamma

    def tau_bounds(self, time_min: float, time_max: float) -> tuple[float, float]:
        """``(tau_lo, tau_hi)`` for T_left in [time_min, time_max] [s]."""
        w = self.omega
        lo = min(time_min, time_max)
        return math.exp(w * lo), math.exp(w * time_max)

    @staticmethod
    def _cheapest(G, a, rows, t_lo: float, t_hi: float, why: str) -> np.ndarray:
        """The cheapest of the QPs min 1/2 x'Gx - a'x, C' x >= rhs, one per piece of
        [t_lo, t_hi] (:data:`TIME_PIECES`), ``rows(t_a, t_b)`` giving each piece's
        ``(C, rhs)``; one QP where the range is empty.

        Raises:
            ValueError: no piece's constraints can all hold (``why``).
        """
        best, best_cost = None, math.inf
        for i in range(TIME_PIECES):
            a_t = t_lo + (t_hi - t_lo) * i / TIME_PIECES
            b_t = t_lo + (t_hi - t_lo) * (i + 1) / TIME_PIECES
            C, rhs = rows(a_t, b_t)
            try:
                x = quadprog.solve_qp(G, a, C, rhs, 0)[0]
            except ValueError:
                continue
            cost = 0.5 * float(x @ G @ x) - float(a @ x)
            if cost < best_cost:
                best, best_cost = x, cost
            if t_hi - t_lo <= 0.0:
                break
        if best is None:
            raise ValueError(f"step adjustment: {why}")
        return best

    def _constraints(self, low, high, rot, swing, t_a: float, t_b: float, p=None):
        """``(C, rhs)`` of C' x >= rhs: the step box (in the walking frame ``rot``), tau in
        [e^(w t_a), e^(w t_b)], the swing speed bound through the chord of T_left(tau)
        over that interval, and the reach ahead of the COM (3) where ``p`` gives the
        COM."""
        w, v = self.omega, self.spec.swing_speed_max
        tau_a, tau_b = math.exp(w * t_a), math.exp(w * t_b)
        (hx, hy), (lx, ly) = rot.tolist()
        rows = [
            ([hx, hy, 0.0], low[0]),
            ([-hx, -hy, 0.0], -high[0]),
            ([lx, ly, 0.0], low[1]),
            ([-lx, -ly, 0.0], -high[1]),
            ([0.0, 0.0, 1.0], tau_a),
            ([0.0, 0.0, -1.0], -tau_b),
        ]
        k = (t_b - t_a) / (tau_b - tau_a) if tau_b > tau_a else 0.0  # chord slope [s]
        # The horizontal motion's time T_h = scale T_left - shift (horizontal_time), with
        # T_left replaced by its chord t_a + k (tau - tau_a) (below it).
        scale, shift = self.horizontal_time(p, 0.5 * (t_a + t_b))
        reach = v * (scale * (t_a - k * tau_a) - shift)
        sw = rot @ np.asarray(swing, dtype=float)
        # |u_i - s_i| <= v T_h, per axis of the walking frame.
        rows.append(([-hx, -hy, v * scale * k], -sw[0] - reach))
        rows.append(([hx, hy, v * scale * k], sw[0] - reach))
        rows.append(([-lx, -ly, v * scale * k], -sw[1] - reach))
        rows.append(([lx, ly, v * scale * k], sw[1] - reach))
        R = self.spec.reach_ahead
        if p is not None and p.com is not None:
            # The COM at the touch-down, the CoP held at c: x(T) = c + e tau / 2 + k / tau,
            # e = xi - c, k = x0 - c - e / 2; along the walking direction h:
            # h.u <= R + h.c + (h.e / 2) tau + (h.k) / tau, the last term replaced by a
            # line below it on [tau_a, tau_b] (chord where concave, tangent where convex).
            c = np.asarray(p.cop, dtype=float)
            e = np.asarray(p.dcm, dtype=float) - c
            kk = np.asarray(p.com, dtype=float) - c - 0.5 * e
            he, hk, hc = hx * e[0] + hy * e[1], hx * kk[0] + hy * kk[1], hx * c[0] + hy * c[1]
            if hk < 0.0 and tau_b > tau_a:
                slope = (hk / tau_b - hk / tau_a) / (tau_b - tau_a)
                icpt = hk / tau_a - slope * tau_a
            else:
                mid = 0.5 * (tau_a + tau_b)
                slope = -hk / (mid * mid)
                icpt = hk / mid - slope * mid
            rows.append(([-hx, -hy, 0.5 * he + slope], -(R + hc + icpt)))
        C = np.array([r[0] for r in rows]).T
        return C, np.array([r[1] for r in rows])

    @staticmethod
    def horizontal_time(p: StepProblem | None, time_left: float) -> tuple[float, float]:
        """``(scale, shift)``: the time the re-aimed sole has for its horizontal motion is
        T_h = max(h T_left - (1 - h) e, T_left / 2) (h the horizontal fraction of the
        re-timed swing, e the time since lift-off: :class:`~biped_dcm.swing.
        RetargetedSwing` ends the horizontal motion at h of the swing, but no sooner than
        halfway through the time left), each branch linear in T_left; the branch larger at
        ``time_left`` as ``T_h = scale T_left - shift`` (either branch is at most T_h, so
        the speed bound it gives is never looser than the true one)."""
        if p is None:
            return 1.0, 0.0
        h, e = float(p.horizontal_fraction), float(p.swing_elapsed)
        if h * time_left - (1.0 - h) * e >= RETARGET_MIN_SHARE * time_left:
            return h, (1.0 - h) * e
        return RETARGET_MIN_SHARE, 0.0

    def solve(self, p: StepProblem) -> StepDecision:
        """The decision for ``p``: over two steps when ``p.second`` is given and the
        horizon is 2 (falling back to one step if the second step's limits cannot hold
        with the first's), else over one.

        Raises:
            ValueError: the constraints cannot all hold (quadprog's "constraints are
                inconsistent"); the caller keeps its plan.
        """
        if p.second is not None and self.spec.horizon >= 2:
            try:
                return self._solve_two(p)
            except ValueError:
                pass
        return self._solve_one(p)

    def second_step_map(self, q: SecondStep) -> tuple[float, float]:
        """``(A, B)`` of the DCM at the end of the next step, xi2 = A xi1 + B u1 +
        (1 - A - B) p, p the stance footprint, xi1 the DCM at the touch-down: the ZMP
        ramps from p to u1 over the double support D, then rests on u1 for T2 - D.
        A = e^(w T2); B = 1 - e^(w (T2 - D)) (e^(w D) - 1) / (w D) (1 - e^(w T2) without
        double support)."""
        w = self.omega
        D = float(q.double_support)
        s2 = math.exp(w * (float(q.duration) - D))
        a = math.exp(w * D)
        g = math.expm1(w * D) / (w * D) if D > 0.0 else 1.0
        return s2 * a, 1.0 - s2 * g

    def _second_rows(self, q: SecondStep) -> list:
        """Rows (coefficients over x = (u1, tau, u2), rhs) of C' x >= rhs for u2: the
        step box from u1 in the next step's walking frame (length back / ahead, width
        to the other side, never across u1) and the legs' span from the stance
        footprint (an inscribed polygon of :data:`SPAN_SIDES` sides)."""
        s = self.spec
        rot = self.frame(q.heading)
        (hx, hy), (lx, ly) = rot.tolist()
        ahead = min(s.step_length_forward, max(float(q.ahead), 0.0))
        sd = float(q.side)
        rows = [
            ([-hx, -hy, 0.0, hx, hy], -s.step_length_backward),
            ([hx, hy, 0.0, -hx, -hy], -ahead),
            ([-sd * lx, -sd * ly, 0.0, sd * lx, sd * ly], s.width_min),
            ([sd * lx, sd * ly, 0.0, -sd * lx, -sd * ly], -s.width_max),
        ]
        p = np.asarray(q.stance, dtype=float)
        base = math.atan2(hy, hx)
        half = math.pi / SPAN_SIDES
        reach = LEG_SPAN * math.cos(half)
        for i in range(SPAN_SIDES):
            nx, ny = math.cos(base + half + 2 * half * i), math.sin(base + half + 2 * half * i)
            rows.append(([0.0, 0.0, 0.0, -nx, -ny], -reach - nx * p[0] - ny * p[1]))
        return rows

    def _solve_two(self, p: StepProblem) -> StepDecision:
        """The two-step QP (module docstring), x = (u1_x, u1_y, tau, u2_x, u2_y)."""
        s, w, q = self.spec, self.omega, p.second
        grow, gamma = self.offset_map(p.double_support)
        c = np.asarray(p.cop, dtype=float)
        e = np.asarray(p.dcm, dtype=float) - c
        ps = np.asarray(q.stance, dtype=float)
        A, B = self.second_step_map(q)
        iA = math.exp(-w * float(q.duration))  # 1 / A
        D = float(q.double_support)
        bA = iA - (math.expm1(w * D) / (w * D) * math.exp(-w * D) if D > 0.0 else 1.0)  # B / A
        z2, I2 = np.zeros((2, 1)), np.eye(2)
        # Least-squares terms (weight, M (k, 5), m (k,)): weight |M x - m|^2.
        terms = [
            (s.weight_step, np.hstack([I2, z2, 0 * I2]), np.asarray(p.footprint_nominal)),
            (s.weight_time, np.array([[0.0, 0.0, 1.0, 0.0, 0.0]]),
             np.array([math.exp(w * p.time_nominal)])),
            (s.weight_step_next, np.hstack([0 * I2, z2, I2]), np.asarray(q.footprint_nominal)),
            # b1 = E tau e + gamma (c - u1) (2)
            (s.weight_offset, np.hstack([-gamma * I2, grow * e[:, None], 0 * I2]),
             np.asarray(p.offset_nominal) - gamma * c),
            # b2 = E (xi2 - u1) + gamma (u1 - u2) (2) at the end of the double support
            # after u2's touch-down, xi2 = A (c + tau e) + B u1 + (1 - A - B) p, referred
            # back to the touch-down of u1 (divided by A = e^(w T2), its growth over the
            # next step); written with 1/A and B/A, finite however long the step.
            (s.weight_offset_next,
             np.hstack([(grow * (bA - iA) + gamma * iA) * I2, grow * e[:, None],
                        -gamma * iA * I2]),
             iA * np.asarray(q.offset_nominal) - grow * c - grow * (iA - 1.0 - bA) * ps),
        ]  # fmt: skip
        G = sum(wt * M.T @ M for wt, M, _ in terms)
        a = sum(wt * M.T @ m for wt, M, m in terms)
        low, high = self.box(p.stance, p.side, p.heading)
        rot = self.frame(p.heading)
        extra = self._second_rows(q)
        Ce = np.array([r[0] for r in extra]).T
        re = np.array([r[1] for r in extra])
        t_lo, t_hi = min(p.time_min, p.time_max), p.time_max

        def rows(a_t: float, b_t: float):
            C1, r1 = self._constraints(low, high, rot, p.swing, a_t, b_t, p)
            C = np.hstack([np.vstack([C1, np.zeros((2, C1.shape[1]))]), Ce])
            return C, np.concatenate([r1, re])

        x = self._cheapest(G, a, rows, t_lo, t_hi, "the two-step limits cannot all hold")
        tau_lo, tau_hi = self.tau_bounds(t_lo, t_hi)
        u, u2 = x[:2].copy(), x[3:].copy()
        tau = float(min(max(x[2], tau_lo), tau_hi))
        xi1 = c + tau * e
        xf = np.array([u[0], u[1], tau, u2[0], u2[1]])
        return StepDecision(
            footprint=u,
            time_left=math.log(tau) / w,
            tau=tau,
            offset=xi1 - u,
            footprint_next=u2,
            offset_next=A * xi1 + B * u + (1.0 - A - B) * ps - u2,
            cost=float(sum(wt * np.sum((M @ xf - m) ** 2) for wt, M, m in terms)),
        )

    def _solve_one(self, p: StepProblem) -> StepDecision:
        """The one-step QP (module docstring)."""
        s, w = self.spec, self.omega
        wu, wt, wb = s.weight_step, s.weight_time, s.weight_offset
        grow, gamma = self.offset_map(p.double_support)
        c = np.asarray(p.cop, dtype=float)
        e = np.asarray(p.dcm, dtype=float) - c
        eg = grow * e
        r = gamma * c - np.asarray(p.offset_nominal, dtype=float)
        un = np.asarray(p.footprint_nominal, dtype=float)
        tn = math.exp(w * p.time_nominal)
        # J / 2 with b - b_nom = r + tau E e - gamma u (2): 1/2 x'Gx - a'x, x = (u, tau).
        g2 = wb * gamma * gamma
        G = np.array(
            [
                [wu + g2, 0.0, -wb * gamma * eg[0]],
                [0.0, wu + g2, -wb * gamma * eg[1]],
                [-wb * gamma * eg[0], -wb * gamma * eg[1], wt + wb * float(eg @ eg)],
            ]
        )
        a = np.array(
            [
                wu * un[0] + wb * gamma * r[0],
                wu * un[1] + wb * gamma * r[1],
                wt * tn - wb * float(eg @ r),
            ]
        )
        low, high = self.box(p.stance, p.side, p.heading)
        rot = self.frame(p.heading)
        t_lo, t_hi = min(p.time_min, p.time_max), p.time_max

        def rows(a_t: float, b_t: float):
            return self._constraints(low, high, rot, p.swing, a_t, b_t, p)

        x = self._cheapest(G, a, rows, t_lo, t_hi, "the step limits cannot all hold")
        tau_lo, tau_hi = self.tau_bounds(t_lo, t_hi)
        u = x[:2].copy()
        tau = float(min(max(x[2], tau_lo), tau_hi))
        db = r + tau * eg - gamma * u  # b - b_nom by (2)
        return StepDecision(
            footprint=u,
            time_left=math.log(tau) / w,
            tau=tau,
            offset=c + tau * e - u,
            cost=wu * float(np.sum((u - un) ** 2)) + wt * (tau - tn) ** 2 + wb * float(db @ db),
        )
