"""Ending a sweep's run once its push is decided.

A sweep asks one question of a run: was the push recovered (:func:`~biped_dcm.results.
summarize`'s ``recovered_at``, judged by the scenario's ``[recovery]``)? Two things
decide it before the run's end:

- **a foot condition broken** (a stance sole slid or tilted past its bound, a swinging
  foot took too much from the ground, from the push's start on): the push is not
  recovered whatever follows, so the run may stop at once;
- **settled**: the push is over and the DCM has stayed within ``recovery.dcm_error`` of
  the plan, with no foot condition broken, for a whole ``hold`` (by default one step
  time: a full support exchange on the plan again). The rest of the run is then the
  unpushed walk, which the scenario walks.

A fall ends a run by itself. Whether the margins stay what the full runs give is
tested (``tests/test_sweep.py``); ``biped-dcm sweep --no-early-stop`` runs every run to
its end.
"""

from __future__ import annotations

import math

from biped_dcm.pushes import PushSchedule
from biped_dcm.results import dcm_error, first_violation
from biped_dcm.scenario import Scenario

#: How often [s] a run is looked at: the run goes on at most this long past the moment
#: its push was decided (looking costs a copy of the feet's series).
CHECK_PERIOD = 0.05


class PushDecided:
    """``run_scenario``'s ``stop_when`` for a sweep's run: a text once the push is decided
    (see the module), else ``None``.

    Args:
        scenario: the run's scenario (its pushes, ``[recovery]`` and tick).
        hold: how long [s] the DCM must stay on the plan after the last push before
            the run counts as settled; default the plan's step time.
    """

    def __init__(self, scenario: Scenario, hold: float | None = None) -> None:
        dt = scenario.sim.dt
        schedule = PushSchedule(scenario.pushes, dt)
        n = len(scenario.pushes)
        self.first = min((schedule.window(i)[0] for i in range(n)), default=0)
        self.after = max((schedule.window(i)[1] for i in range(n)), default=0)
        hold = scenario.plan.step_time if hold is None else hold
        self.hold_ticks = max(1, math.ceil(hold / dt - 1e-9))
        self.spec = scenario.recovery
        self.dt = dt
        self.every = max(1, round(CHECK_PERIOD / dt))  # ticks between two looks

    def __call__(self, log, backend) -> str | None:
        n = log.ticks
        if n <= self.first or n % self.every:
            return None
        series = backend.run_series() if hasattr(backend, "run_series") else {}
        broken = first_violation(series, self.spec, self.first, n)
        if broken is not None:
            (_, key, *_), tick = broken
            return f"not recovered: recovery.{key} broken at t = {tick * self.dt:.3f} s"
        start = n - self.hold_ticks
        if start < self.after:
            return None
        if float(dcm_error(log, start, n).max()) <= self.spec.dcm_error:
            return (
                f"settled: the DCM within {1000 * self.spec.dcm_error:g} mm of the plan "
                f"for {self.hold_ticks * self.dt:g} s after the push"
            )
        return None
