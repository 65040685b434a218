"""The loop's step-adjustment stage: between the support phase and the targets, it runs
the adapter and swaps the plan (docs/stepping.md).

Per tick, in single support of a step k that has a next footprint (k + 1 < n), every
``[stepping] period``, until ``freeze`` before the touch-down:

1. The ankle first. The end-of-step ZMP offset that brings the measured DCM onto the
   current plan at the touch-down, d = tau/(tau - 1) (xi - xi_ref(t)) (eq. 15), is
   compared with ``ankle_share`` of the sole's half-size (less the ZMP margin): if it
   fits, the ankle suffices and nothing moves.
2. Otherwise the adapter (:class:`~.adapter.StepAdapter`) decides footprint k+1 and
   the touch-down time, assuming the CoP held at the stance footprint plus d clipped
   to that share, against the step's nominal footprint, time and DCM offset (those of
   the plan when the step's single support began); with ``horizon = 2`` and a step
   after the next in the plan, also footprint k+2, against the plan's DCM offset at the
   end of step k+1. With ``double_support_min`` shorter than the plan's double support
   after the touch-down, it decides twice, the offsets judged at the end of either
   ramp against the nominal plan with that ramp, and keeps the cheaper decision (its
   cost J in one unit; a two-step answer before a one-step fallback, whose J lacks the
   second step's terms): a push the plan's ramp can absorb keeps it; a step once given
   the short ramp keeps it (the plan's may give way to it as a push goes on, never the
   other way).
3. If the decision moves the footprint more than 1 mm or the touch-down by a tick, the
   plan is re-made (:func:`~.replan.adapted_plan`) and the swing re-aimed
   (:class:`~biped_dcm.swing.RetargetedSwing`); the new plan is returned for the loop,
   the controllers and the backend to use from this tick on.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from biped_dcm.gait import gait_schedule
from biped_dcm.planner import DcmPlan
from biped_dcm.stepping.adapter import SecondStep, StepAdapter, StepDecision, StepProblem
from biped_dcm.stepping.replan import adapted_plan, heading, lateral_side, with_double_support
from biped_dcm.stepping.settings import SteppingSpec
from biped_dcm.swing import SWING_HORIZONTAL_FRACTION, RetargetedSwing, SwingTrajectory

#: A decision re-makes the plan only if it moves the footprint more than this [m].
MOVE_TOLERANCE = 1e-3


class SteppingStage:
    """Runs the adapter on the measured DCM and keeps the current plan.

    Args:
        spec: the ``[stepping]`` settings.
        plan: the scenario's plan (the nominal one).
        dt: tick [s].
        sole: sole length and width [m].
        zmp_margin: the controller's ZMP margin inside the sole [m].
        stance_width: lateral distance of the feet side by side [m] (the first swing
            starts beside footprint 0).
        clearance: swing apex above the ground [m].

    Attributes:
        plan: the current plan.
        nominal: the scenario's plan.
        swing: the current step's swing sole path (re-aimed on adaptation), or None.
        decisions: ``(t, step, footprint (2,), t_touchdown)`` of every re-plan.
        last: the last decision and its problem (for the recording), or None.
        solves: adapter solves; failures: solves quadprog found infeasible (the plan
            was kept); solve_time: wall time in the adapter and re-plans [s].
    """

    def __init__(
        self,
        spec: SteppingSpec,
        plan: DcmPlan,
        dt: float,
        sole: tuple[float, float],
        zmp_margin: float,
        stance_width: float,
        clearance: float,
    ) -> None:
        self.spec = spec
        self.adapter = StepAdapter(spec, plan.omega)
        self.plan = plan
        self.nominal = plan
        self.dt = dt
        self.period = spec.period_ticks(dt)
        half = 0.5 * np.asarray(sole, dtype=float) - zmp_margin
        self.ankle = spec.ankle_share * np.maximum(half, 0.0)
        self.stance_width = stance_width
        self.clearance = clearance
        self.swing: SwingTrajectory | RetargetedSwing | None = None
        self.decisions: list[tuple[float, int, np.ndarray, float]] = []
        self.last: tuple[StepProblem, StepDecision] | None = None
        self.solves = 0
        self.failures = 0
        self.solve_time = 0.0
        self._step = -1
        self._nominal: tuple[np.ndarray, float, float] | None = None
        self._candidates: list[tuple[float, np.ndarray, SecondStep | None]] = []
        self._rows: dict[str, np.ndarray] | None = None

    def _begin(self, k: int) -> None:
        """Record step k's nominal footprint, touch-down and lift-off, the nominal DCM
        offsets for each double support the decision may give step k+1; its swing."""
        plan = self.plan
        u = np.array(plan.footsteps[k + 1])
        contacts = gait_schedule(plan, self.stance_width).steps[k]
        self._nominal = (u, plan.step_end(k), contacts.t_liftoff)
        self._support = contacts.support
        # The offsets are judged at the end of the double support after each touch-down.
        # The plan's is always a candidate; double_support_min, where shorter, is another
        # (its nominal offsets those of the plan with the short ramp), and each decision
        # takes the cheaper of the two (_decide).
        self._candidates = [self._candidate(plan, k, float(plan.double_supports[k + 1]))]
        short = self.spec.double_support_min
        if short < plan.double_supports[k + 1]:
            self._candidates.append(
                self._candidate(with_double_support(plan, k + 1, short), k, short)
            )
        start = np.array([*contacts.swing_from, 0.0])
        self.swing = SwingTrajectory(
            start,
            np.array([*u, 0.0]),
            contacts.t_liftoff,
            contacts.t_touchdown - contacts.t_liftoff,
            self.clearance,
            SWING_HORIZONTAL_FRACTION,
        )
        self._step = k
        self.last = None

    def _candidate(self, plan: DcmPlan, k: int, ds: float) -> tuple:
        """``(ds, b_nom, second)`` for step k+1's double support ``ds`` [s] on ``plan``
        (the plan with that double support): the nominal offset at its end and, for the
        two-step horizon, the step after next."""
        u = np.array(plan.footsteps[k + 1])
        b = plan.dcm(plan.step_start(k + 1) + ds) - u
        second = None
        if self.spec.horizon >= 2 and k + 2 < plan.n_steps:
            ref = self.nominal.footsteps
            h2 = heading(ref, k + 1)
            u2 = np.array(plan.footsteps[k + 2])
            second = SecondStep(
                footprint_nominal=u2,
                offset_nominal=plan.dcm(plan.step_start(k + 2) + plan.double_supports[k + 2]) - u2,
                duration=float(plan.step_times[k + 1]),
                double_support=ds,
                stance=np.array(plan.footsteps[k]),
                side=lateral_side(ref, k + 1),
                heading=h2,
                ahead=float(h2 @ (ref[k + 2] - ref[k + 1])),
            )
        return ds, b, second

    def update(self, tick: int, t: float, dcm: np.ndarray, com=None, landed=None) -> DcmPlan | None:
        """The new plan if this tick's decision re-made it, else None.

        ``landed``: optional, ``landed(side)`` is where the robot's ``side`` foot landed
        as it knows it ((2,) [m], from its sensors; None: where the plan put it). The
        step box is then laid out from the stance foot there, not from its footprint: a
        foot that landed off its footprint moves the box with it, so the next footprint
        keeps ``width_min`` from the foot itself (and the step after next starts from it).
        """
        plan = self.plan
        if t >= plan.t_end:
            return None
        k = plan.step_index(t)
        if k + 1 >= plan.n_steps or plan.phase(t) != "single":
            return None
        if k != self._step:
            self._begin(k)
        if tick % self.period:
            return None
        spec, w = self.spec, plan.omega
        t_td = plan.step_end(k)
        left = t_td - t
        if left <= spec.freeze:
            return None
        c0 = time.perf_counter()
        try:
            foot = None if landed is None else landed(self._support)
            return self._decide(tick, t, k, left, np.asarray(dcm, dtype=float), w, com, foot)
        finally:
            self.solve_time += time.perf_counter() - c0

    def _decide(self, tick, t, k, left, dcm, w, com=None, landed=None) -> DcmPlan | None:
        plan, spec = self.plan, self.spec
        stance = np.asarray(plan.footsteps[k], dtype=float)
        # The step box is laid out from the stance foot where it landed (the plan's ZMP,
        # the ankle check and the CoP held stay on the footprint the controllers act on).
        foot = stance if landed is None else np.asarray(landed, dtype=float)
        tau = math.exp(w * left)
        d = tau / (tau - 1.0) * (dcm - plan.dcm(t))
        if abs(d[0]) <= self.ankle[0] and abs(d[1]) <= self.ankle[1]:
            return None
        u_nom, t_td_nom, liftoff = self._nominal
        candidates = self._candidates
        if landed is not None:  # the step after next starts from the foot too
            candidates = [
                (ds, b, None if sec is None else dataclasses.replace(sec, stance=foot))
                for ds, b, sec in candidates
            ]
        ds0, b0, second0 = candidates[0]
        common = StepProblem(
            stance=foot,
            side=lateral_side(self.nominal.footsteps, k),
            dcm=dcm,
            cop=stance + np.clip(d, -self.ankle, self.ankle),
            swing=self.swing.sample(t).position[:2],
            footprint_nominal=u_nom,
            offset_nominal=b0,
            time_nominal=t_td_nom - t,
            time_min=max(liftoff + spec.swing_time_min - t, spec.freeze),
            time_max=t_td_nom - t,
            heading=heading(self.nominal.footsteps, k),
            second=second0,
            double_support=ds0,
            com=None if com is None else np.asarray(com, dtype=float)[:2],
            swing_elapsed=t - liftoff,
            horizontal_fraction=SWING_HORIZONTAL_FRACTION,
        )
        best = None
        for i, (ds, b_nom, second) in enumerate(candidates):
            problem = (
                common
                if i == 0
                else dataclasses.replace(
                    common, offset_nominal=b_nom, second=second, double_support=ds
                )
            )
            try:
                decision = self.adapter.solve(problem)
            except ValueError:
                continue
            # A two-step answer before a one-step fallback (whose cost lacks the
            # second step's terms), then the cheaper.
            key = (second is not None and decision.footprint_next is None, decision.cost)
            if best is None or key < best[0]:
                best = (key, problem, decision)
        self.solves += 1
        if best is None:
            self.failures += 1
            return None
        _, problem, decision = best
        finite = np.all(np.isfinite(decision.footprint)) and math.isfinite(decision.time_left)
        if decision.footprint_next is not None:
            finite = finite and np.all(np.isfinite(decision.footprint_next))
        if not finite:
            self.failures += 1
            return None
        self.last = (problem, decision)
        dt = self.dt
        t_new = max(round((t + decision.time_left) / dt), tick + 1) * dt
        u, u2 = decision.footprint, decision.footprint_next
        moved = float(np.hypot(*(u - plan.footsteps[k + 1])))
        if u2 is not None:
            moved = max(moved, float(np.hypot(*(u2 - plan.footsteps[k + 2]))))
        ds = problem.double_support
        same_ds = ds == plan.double_supports[k + 1]
        if moved <= MOVE_TOLERANCE and abs(t_new - plan.step_end(k)) < 0.5 * dt and same_ds:
            return None
        new = adapted_plan(plan, k, u, t_new, spec, self.nominal.footsteps, u2, ds)
        # A step once given the short double support keeps it: the plan's ramp may give
        # way to the short one as a push goes on, never the other way (at most one
        # switch of the reference, no chattering between the two).
        if ds != self._candidates[0][0]:
            self._candidates = [c for c in self._candidates if c[0] == ds]
        self.swing = RetargetedSwing(self.swing, t, np.array([u[0], u[1], 0.0]), t_new)
        self.plan = new
        self.decisions.append((t, k, u.copy(), t_new))
        return new

    def describe_last(self) -> str:
        """One line for the recording's events: the last re-plan."""
        t, k, u, t_td = self.decisions[-1]
        text = (
            f"step adjustment: footprint {k + 1} to ({u[0]:.3f}, {u[1]:.3f}) m, "
            f"touch-down at {t_td:.3f} s"
        )
        if self.last is not None and self.last[1].footprint_next is not None:
            u2 = self.plan.footsteps[k + 2]
            text += f"; footprint {k + 2} to ({u2[0]:.3f}, {u2[1]:.3f}) m"
        return text

    def register_channels(self, rec) -> None:
        """The recording's step-adjustment drawings (docs/stepping.md): every footprint
        of the current plan, the swing sole's (re-aimed) path as the adapter models it,
        the step box it used, the capture line (the footprints that would leave the
        nominal DCM offset, over the allowed touch-down times) and its predicted DCM at
        the touch-down."""
        n = self.plan.n_steps
        self._rows = {
            "footprints": rec.channel("world/stepping/footprints", 3 * n, "points3d", every=10),
            "swing": rec.channel("world/stepping/swing", 3, "points3d", every=10),
            "region": rec.channel("world/stepping/region", 12, "strip3d", every=10),
            "capture": rec.channel("world/stepping/capture", 6, "strip3d", every=10),
            "dcm": rec.channel("world/stepping/touchdown_dcm", 3, "points3d", every=10),
        }

    def record(self, tick: int) -> None:
        """Fill this tick's rows (every 10th)."""
        rows = self._rows
        if rows is None or tick % 10:
            return
        fp = self.plan.footsteps
        rows["footprints"][tick] = np.column_stack([fp, np.full(len(fp), 0.003)]).ravel()
        if self.swing is not None:
            rows["swing"][tick] = self.swing.sample(tick * self.dt).position
        if self.last is not None:
            problem, decision = self.last
            low, high = self.adapter.box(problem.stance, problem.side, problem.heading)
            corners = np.array(
                [(low[0], low[1]), (high[0], low[1]), (high[0], high[1]), (low[0], high[1])]
            ) @ self.adapter.frame(problem.heading)  # walking frame -> world
            rows["region"][tick] = np.column_stack([corners, np.full(4, 0.004)]).ravel()
            # The capture line: where the footprint would put the DCM offset at its nominal
            # value (the adapter's (2)), over the allowed times.
            taus = self.adapter.tau_bounds(problem.time_min, problem.time_max)
            ends = [self.adapter.capture_point(problem, tau) for tau in taus]
            rows["capture"][tick] = np.array([[x, y, 0.004] for x, y in ends]).ravel()
            rows["dcm"][tick, :2] = decision.footprint + decision.offset
            rows["dcm"][tick, 2] = 0.005

    def metrics(self) -> dict:
        """The adapter's solve and failure counts (``step_adjustment_max`` is the
        results' own, from the nominal and final plans)."""
        return {
            "stepping_solves": self.solves,
            "stepping_failures": self.failures,
        }
