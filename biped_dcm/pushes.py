"""The scenario's pushes on the loop's tick grid: the one place a push's force is decided.

A push acts on whole ticks: on tick ``k`` (time ``k dt`` to ``(k + 1) dt``) when

    first <= k < first + count,   first = round(start / dt),
                                  count = max(1, round(duration / dt)),

rounding to the nearest tick, halves up. A push on the grid therefore delivers exactly
``force * duration``; a start or duration off the grid is moved to the nearest tick
(and a push shorter than half a tick still acts for one tick), and the results report
the impulse actually delivered. Comparing float times instead (``start <= t < end``)
catches one tick too many for some starts.

The loop asks :meth:`PushSchedule.at` for each tick and hands the answer to the
backend, which applies it: the point mass the summed force, the robot each active push
at its own body and point.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from biped_dcm.scenario import PushSpec


def nearest_tick(t: float, dt: float) -> int:
    """The tick nearest to time ``t`` [s] on a grid of ``dt`` [s] (halves up)."""
    return math.floor(t / dt + 0.5)


@dataclass(frozen=True)
class TickPush:
    """The pushes acting during one tick.

    Attributes:
        force: their summed horizontal force ``(2,)`` [N] (read-only).
        active: the pushes themselves, in scenario order (each acts with its own
            ``force`` at its own ``body`` and ``point``).
    """

    force: np.ndarray
    active: tuple[PushSpec, ...]


_NO_PUSH = TickPush(np.zeros(2), ())
_NO_PUSH.force.setflags(write=False)


class PushSchedule:
    """Which pushes act on which tick (see the module docstring for the rule).

    Args:
        pushes: the scenario's pushes.
        dt: the loop's tick [s].
    """

    def __init__(self, pushes: tuple[PushSpec, ...], dt: float) -> None:
        self.pushes = tuple(pushes)
        self.dt = dt
        #: First tick and number of ticks of each push.
        self.first = [nearest_tick(p.start, dt) for p in self.pushes]
        self.count = [max(1, nearest_tick(p.duration, dt)) for p in self.pushes]
        self._cache: dict[tuple[int, ...], TickPush] = {(): _NO_PUSH}
        # The ticks where the set of acting pushes may change, and the last answer with
        # the range of ticks it holds for (the loop asks tick after tick).
        self._edges = sorted({t for a, c in zip(self.first, self.count, strict=True)
                              for t in (a, a + c)})  # fmt: skip
        self._held = (0, 0, _NO_PUSH)  # [lo, hi) and its TickPush

    def window(self, i: int) -> tuple[int, int]:
        """Ticks ``[first, stop)`` push ``i`` acts on."""
        return self.first[i], self.first[i] + self.count[i]

    def at(self, tick: int) -> TickPush:
        """The pushes acting on ``tick``."""
        lo, hi, held = self._held
        if lo <= tick < hi:
            return held
        k = bisect_right(self._edges, tick)
        lo = self._edges[k - 1] if k > 0 else -(2**62)
        hi = self._edges[k] if k < len(self._edges) else 2**62
        found = self._acting(tick)
        self._held = (lo, hi, found)
        return found

    def _acting(self, tick: int) -> TickPush:
        windows = zip(self.first, self.count, strict=True)
        key = tuple(i for i, (a, c) in enumerate(windows) if a <= tick < a + c)
        found = self._cache.get(key)
        if found is None:
            force = np.zeros(2)
            for i in key:
                force += self.pushes[i].force
            force.setflags(write=False)
            found = TickPush(force, tuple(self.pushes[i] for i in key))
            self._cache[key] = found
        return found

    def force(self, tick: int) -> np.ndarray:
        """Summed force ``(2,)`` [N] on ``tick``."""
        return self.at(tick).force

    def delivered(self, i: int, ticks_run: int | None = None) -> tuple[float, float]:
        """Impulse ``(2,)`` [N s] push ``i`` delivers (in the first ``ticks_run`` ticks)."""
        first, stop = self.window(i)
        if ticks_run is not None:
            stop = min(stop, ticks_run)
        n = max(stop - first, 0)
        fx, fy = self.pushes[i].force
        return (fx * n * self.dt, fy * n * self.dt)
