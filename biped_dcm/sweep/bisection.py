"""Bisection of one case's push impulse on the resolution grid.

The impulses tried are multiples ``i * resolution``, ``i = 1 .. N`` (``N`` the grid
size of :class:`~biped_dcm.sweep.cases.SweepSettings`). The search keeps a bracket
``lo < hi`` of grid indices, ``lo`` survived (index 0, no push, is taken as survived
without a run) and ``hi`` not (index ``N + 1``, past the top, taken as not survived
without a run), and halves it until ``hi = lo + 1``. It assumes that survival is
monotone in the impulse along one direction; each run is judged on its own, so a
non-monotone stretch shows as a margin that single runs confirm at both ends.

The order of the runs depends only on their outcomes, so a case gives the same numbers
whichever engine or worker runs it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from biped_dcm.scenario import Scenario
from biped_dcm.sweep.cases import Case, SweepSettings, pushed

#: Whole-run metrics of the robot kept with each run.
PHYSICAL = ("stance_slip_max", "foot_tilt_max", "swing_contact_impulse", "torque_limit_ratio_max")


@dataclass(frozen=True)
class Outcome:
    """One run of a case at one impulse.

    Attributes:
        impulse: the push's impulse [N s].
        survived: no fall and the push recovered (``recovered_at`` set).
        reason: ``"recovered"``, or why not (the fall's reason, or the recovery
            violation).
        kind: short class of the reason: ``"recovered"``, the fall's physical cause
            (``log.fall_cause``), or ``"not recovered: <recovery key>"``.
        recovered_at: the push's ``recovered_at`` [s] or ``None``.
        fall_time: time of the fall [s] or ``None``.
        metrics: the run's physical metrics (:data:`PHYSICAL`; the robot only).
        sim_time: how long the run was simulated [s].
        stopped_early: why the run ended before its end (its push decided), or ``None``.
    """

    impulse: float
    survived: bool
    reason: str
    kind: str
    recovered_at: float | None
    fall_time: float | None
    metrics: dict | None = None
    sim_time: float | None = None
    stopped_early: str | None = None

    def as_dict(self) -> dict:
        return {
            "impulse": self.impulse,
            "survived": self.survived,
            "reason": self.reason,
            "kind": self.kind,
            "recovered_at": self.recovered_at,
            "fall_time": self.fall_time,
            "metrics": self.metrics,
            "sim_time": self.sim_time,
            "stopped_early": self.stopped_early,
        }


def survives(scenario: Scenario, case: Case, impulse: float, early_stop: bool = True) -> Outcome:
    """Run the scenario once with the case's push of ``impulse`` [N s] and judge it with
    the scenario's recovery criterion (``[recovery]``); ``early_stop``: end the run once
    the push is decided (:class:`~biped_dcm.sweep.early_stop.PushDecided`)."""
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.results import summarize
    from biped_dcm.sweep.early_stop import PushDecided

    sc = pushed(scenario, case, impulse)
    stop = PushDecided(sc) if early_stop else None
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt), stop_when=stop)
    result = summarize(log)
    metrics = {k: result["metrics"][k] for k in PHYSICAL if k in result["metrics"]} or None
    run = {"metrics": metrics, "sim_time": result["sim_time"], "stopped_early": log.stopped_early}
    if log.fell:
        reason = f"fell at {log.fall_time:.3f} s ({log.fall_cause}): {log.fall_reason}"
        t_fall = float(log.fall_time)
        return Outcome(impulse, False, reason, str(log.fall_cause), None, t_fall, **run)
    if log.error:
        # A solver failure with no physical cause found ends the run without a fall.
        t_end = log.ticks * log.dt
        reason = f"solver failure at {t_end:.3f} s: {log.error}"
        return Outcome(impulse, False, reason, "solver", None, None, **run)
    (p,) = result["pushes"]
    if p["recovered_at"] is None:
        why = str(p["recovery_violation"])
        m = re.search(r"recovery\.(\w+)", why)
        kind = f"not recovered: {m.group(1)}" if m else "not recovered"
        return Outcome(impulse, False, f"not recovered: {why}", kind, None, None, **run)
    recovered_at = float(p["recovered_at"])
    return Outcome(impulse, True, "recovered", "recovered", recovered_at, None, **run)


def bisect_case(scenario: Scenario, settings: SweepSettings, case: Case) -> dict:
    """The case's row of the results: largest impulse survived (``impulse_max``),
    smallest not survived (``impulse_fail``, ``None`` if the top of the grid survived),
    the runs, the reasons met and every run tried (``trials``)."""
    res, n = settings.resolution, settings.grid_size
    lo, hi = 0, n + 1
    trials: list[Outcome] = []
    while hi - lo > 1:
        mid = (lo + hi) // 2
        out = survives(scenario, case, round(mid * res, 9), settings.early_stop)
        trials.append(out)
        if out.survived:
            lo = mid
        else:
            hi = mid
    fail = next((t for t in trials if t.impulse == round(hi * res, 9)), None)
    best = next((t for t in trials if t.impulse == round(lo * res, 9)), None)
    from biped_dcm.results import json_safe

    return json_safe(
        {
            "direction_deg": case.direction_deg,
            "phase": case.phase,
            "push_start": case.push_start,
            "duration": case.duration,
            "impulse_max": round(lo * res, 9),
            "impulse_fail": round(hi * res, 9) if hi <= n else None,
            "runs": len(trials),
            "fail_reasons": sorted({t.kind for t in trials if not t.survived}),
            "reason_fail": fail.reason if fail is not None else None,
            "metrics_max": best.metrics if best is not None else None,
            "trials": [t.as_dict() for t in trials],
        }
    )
