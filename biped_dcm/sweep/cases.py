"""The cases of a sweep: one per push direction and moment of single support.

A case fixes the push's direction (0 deg = +x forward, 90 deg = +y left, world frame),
its start (a fraction ``phase`` of step ``step``'s single support) and its duration;
the bisection then varies only its impulse.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from biped_dcm.errors import UsageError
from biped_dcm.scenario import PushSpec, Scenario


@dataclass(frozen=True)
class SweepSettings:
    """What a sweep varies and how finely.

    Attributes:
        directions: number of push directions, evenly spaced from 0 deg (+x).
        phases: fractions of the single support of ``step`` at which pushes start,
            each in [0, 1).
        step: 0-based planner step whose single support is pushed (its stance foot is
            ``plan.footsteps[step]``); the default 1 is the second step.
        duration: push duration [s].
        max_impulse: largest impulse tried [N s].
        resolution: impulse grid of the bisection [N s]; impulses tried are multiples
            of it up to ``max_impulse``.
        early_stop: end each run once its push is decided
            (:class:`~biped_dcm.sweep.early_stop.PushDecided`); the margins are the
            same as with every run run to its end.
    """

    directions: int = 8
    phases: tuple[float, ...] = (0.5,)
    step: int = 1
    duration: float = 0.1
    max_impulse: float = 20.0
    resolution: float = 0.25
    early_stop: bool = True

    def __post_init__(self) -> None:
        if self.directions < 1:
            raise UsageError(f"--directions must be at least 1, got {self.directions}")
        if not self.phases:
            raise UsageError("--phases needs at least one phase")
        for p in self.phases:
            if not (math.isfinite(p) and 0.0 <= p < 1.0):
                raise UsageError(f"--phases: each phase must be in [0, 1), got {p:g}")
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise UsageError(f"--duration must be > 0 s, got {self.duration:g}")
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise UsageError(f"--resolution must be > 0 N s, got {self.resolution:g}")
        if not (math.isfinite(self.max_impulse) and self.max_impulse >= self.resolution):
            raise UsageError(
                f"--max-impulse must be at least the resolution ({self.resolution:g} N s), "
                f"got {self.max_impulse:g}"
            )

    @property
    def grid_size(self) -> int:
        """Number N of impulses on the grid: ``resolution * 1 .. resolution * N``."""
        return int(math.floor(self.max_impulse / self.resolution + 1e-9))

    @property
    def runs_per_case(self) -> int:
        """Runs a case's bisection takes at most: ceil(log2(N + 1))."""
        return max(1, math.ceil(math.log2(self.grid_size + 1)))

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["phases"] = list(self.phases)
        return d


@dataclass(frozen=True)
class Case:
    """One direction x phase of a sweep.

    Attributes:
        direction_deg: push direction [deg], 0 = +x, 90 = +y.
        phase: fraction of the step's single support at which the push starts.
        push_start: the push's start [s].
        duration: the push's duration [s].
    """

    direction_deg: float
    phase: float
    push_start: float
    duration: float

    @property
    def key(self) -> tuple[float, float]:
        return (self.direction_deg, self.phase)

    def unit(self) -> tuple[float, float]:
        """Unit direction ``(2,)``; exact zeros and ones on the axes."""
        a = math.radians(self.direction_deg)
        c, s = math.cos(a), math.sin(a)
        return (0.0 if abs(c) < 1e-12 else c, 0.0 if abs(s) < 1e-12 else s)

    def push(self, impulse: float) -> PushSpec:
        """The case's push delivering ``impulse`` [N s] on the whole-body COM."""
        ux, uy = self.unit()
        f = impulse / self.duration
        return PushSpec(start=self.push_start, duration=self.duration, force=(f * ux, f * uy))


def single_support(scenario: Scenario, step: int) -> tuple[float, float]:
    """Start and end [s] of step ``step``'s single support in the scenario's plan."""
    from biped_dcm.loop import build_plan

    plan = build_plan(scenario)
    if not 0 <= step < plan.n_steps:
        raise UsageError(f"--step must be in 0..{plan.n_steps - 1} for this plan, got {step}")
    for seg in plan.segments:
        if seg.step_index == step and seg.phase == "single":
            return seg.t_start, seg.t_start + seg.duration
    raise UsageError(f"--step {step} has no single support")  # pragma: no cover


def make_cases(scenario: Scenario, settings: SweepSettings) -> list[Case]:
    """Every direction x phase, phases outer; push starts rounded to the microsecond."""
    t0, t1 = single_support(scenario, settings.step)
    cases = []
    for phase in settings.phases:
        start = round(t0 + phase * (t1 - t0), 6)
        for i in range(settings.directions):
            deg = round(360.0 * i / settings.directions, 6)
            cases.append(Case(deg, float(phase), start, settings.duration))
    return cases


def pushed(scenario: Scenario, case: Case, impulse: float) -> Scenario:
    """The scenario with its pushes replaced by the case's push of ``impulse`` [N s]."""
    return dataclasses.replace(scenario, pushes=(case.push(impulse),))
