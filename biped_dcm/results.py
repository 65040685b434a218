"""Metrics, the results JSON of a run, expectations, and JUnit XML.

The JSON fields are a contract with users' CI: add, never rename.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from biped_dcm.loop import RunLog
from biped_dcm.pushes import PushSchedule
from biped_dcm.scenario import EXPECT_THRESHOLDS, RecoverySpec
from biped_dcm.sensing.settings import sensing_resolved
from biped_dcm.stepping.settings import stepping_resolved

#: A push counts as recovered once the DCM error is back under this [m] (the default of
#: ``recovery.dcm_error``).
RECOVERY_TOLERANCE = RecoverySpec().dcm_error

#: Per-tick physical series (RunLog.series) behind each recovery condition: series name,
#: RecoverySpec threshold, what it means, unit scale and unit.
_RECOVERY_CHECKS = (
    ("stance_slip", "sole_slip", "a stance sole slid", 1000.0, "mm"),
    ("foot_tilt", "sole_tilt", "a loaded sole tilted", 1.0, "rad"),
    ("swing_impulse", "swing_impulse", "a swinging foot took", 1.0, "N s"),
    ("sole_overlap", "sole_overlap", "the soles overlapped", 1000.0, "mm"),
)


def _recovery(
    err, series, spec, dt: float, i0: int, i_end: int, i1: int
) -> tuple[int | None, str | None]:
    """Whether and when a push with ticks ``[i0, i_end)`` is recovered; the next push
    (or the run's end) is at tick ``i1``.

    Recovered on the first tick in ``[i_end, i1)`` with the DCM error back within
    ``spec.dcm_error``, provided that from the push's start until the next push (or the
    run's end) no stance sole slid more than ``spec.sole_slip``, no loaded sole tilted
    more than ``spec.sole_tilt``, no swinging foot took more than
    ``spec.swing_impulse`` from the ground and the soles did not overlap more than
    ``spec.sole_overlap`` (the robot's per-tick ``series``; the point mass has none).
    The feet are judged past the DCM's return too: at the margins the catching sole
    starts to slide just after the DCM is back.

    Returns:
        (that tick or ``None``, ``None`` or why the push was not recovered).
    """
    if i_end >= i1:
        return None, "no tick after the push's end (before the next push or the run's end)"
    broken = first_violation(series, spec, i0, i1)
    if broken is not None:
        (name, key, what, scale, unit), tick = broken
        peak = scale * float(np.max(series[name][i0:i1]))
        return None, (
            f"{what} {peak:.3g} {unit}, over recovery.{key} = "
            f"{scale * getattr(spec, key):g} {unit} from t = {tick * dt:.3f} s"
        )
    back = np.nonzero(err[i_end:i1] <= spec.dcm_error)[0]
    if not len(back):
        return None, (
            f"the DCM was not back within {1000 * spec.dcm_error:g} mm of the plan "
            f"(recovery.dcm_error) by t = {(i1 - 1) * dt:.3f} s"
        )
    return i_end + int(back[0]), None


def dcm_error(log: RunLog, start: int, stop: int) -> np.ndarray:
    """The true DCM's distance from the plan [m] on ticks ``[start, stop)`` (MuJoCo's
    state on the robot, not the controller's estimate): what the ``dcm_error_*`` metrics
    and the recovery of a push are judged on."""
    e = log.dcm_true[start:stop] - log.dcm_planned[start:stop]
    return np.hypot(e[:, 0], e[:, 1])


def first_violation(series: dict, spec: RecoverySpec, start: int, stop: int):
    """The first of the feet's recovery conditions broken on ticks ``[start, stop)`` of
    the per-tick ``series``: ``(its _RECOVERY_CHECKS row, tick)`` or ``None``."""
    for check in _RECOVERY_CHECKS:
        values = series.get(check[0])
        if values is None:
            continue
        over = np.nonzero(values[start:stop] > getattr(spec, check[1]))[0]
        if len(over):
            return check, start + int(over[0])
    return None


def _vec(v) -> list[float] | None:
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(v)):
        return None
    return [float(x) for x in v]


def _num(x) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def summarize(log: RunLog) -> dict[str, Any]:
    """The results dictionary of a run (see README, "Results JSON")."""
    sc, plan, n, dt = log.scenario, log.plan, log.ticks, log.dt
    t = log.time[:n]
    err = dcm_error(log, 0, n)

    nominal = log.plan_nominal or plan
    steps = []
    for k in range(plan.n_steps):
        t0, t1 = plan.step_start(k), plan.step_end(k)
        tick_end = int(round(t1 / dt))
        measured = log.dcm_true[tick_end] if tick_end < n else None
        steps.append(
            {
                "index": k,
                "t_start": t0,
                "t_end": t1,
                "t_end_planned": nominal.step_end(k),
                "double_support": float(plan.double_supports[k]),
                "footprint": _vec(nominal.footsteps[k]),
                "footprint_adapted": _vec(plan.footsteps[k]),
                "zmp_planned": _vec(plan.footsteps[k]),
                "dcm_end_planned": _vec(plan.dcm_at_step_start[k + 1]),
                "dcm_end_measured": _vec(measured),
                "dcm_end_error": _num(np.linalg.norm(measured - plan.dcm_at_step_start[k + 1]))
                if measured is not None
                else None,
            }
        )

    schedule = PushSchedule(sc.pushes, dt)
    stepped = n - 1 if log.error else n  # a solver failure's tick was logged, not stepped
    pushes = []
    for i, p in enumerate(sc.pushes):
        first, stop = schedule.window(i)
        i0 = min(first, n)
        nxt = [schedule.first[j] for j in range(len(sc.pushes)) if schedule.first[j] > first]
        i1 = min(min(nxt) if nxt else n, n)
        window = err[i0:i1]
        recovered_at, violation = _recovery(err, log.series, sc.recovery, dt, i0, min(stop, i1), i1)
        delivered = schedule.delivered(i, stepped)
        pushes.append(
            {
                "index": i,
                "start": p.start,
                "duration": p.duration,
                "force": list(p.force),
                "body": p.body,
                "impulse": [delivered[0], delivered[1]],
                "impulse_norm": float(np.hypot(*delivered)),
                "applied_start": first * dt,
                "applied_ticks": stop - first,
                "dcm_error_peak": _num(window.max()) if len(window) else None,
                "recovered_at": None if recovered_at is None else float(t[recovered_at]),
                "recovery_violation": violation,
            }
        )

    metrics: dict[str, Any] = {
        "dcm_error_max": _num(err.max()) if n else None,
        "dcm_error_final": _num(err[-1]) if n else None,
        "dcm_error_rms": _num(np.sqrt(np.mean(err**2))) if n else None,
        "zmp_saturated_ticks": int(log.saturated[:n].sum()),
    }
    ends = [s["dcm_end_error"] for s in steps if s["dcm_end_error"] is not None]
    metrics["dcm_end_error_max"] = max(ends) if ends else None
    if sc.pushes and n:
        i_end = min(max(schedule.window(i)[1] for i in range(len(sc.pushes))), n - 1)
        base = err[i_end]
        metrics["dcm_error_growth"] = _num(err[-1] / base) if base > 0 else None
    if n:
        com_final = log.com_true[n - 1, :2]
        metrics["com_error_final"] = _num(np.linalg.norm(com_final - plan.sample(t[-1]).com))
    if pushes:
        waits = [
            None
            if p["recovered_at"] is None
            else p["recovered_at"] - (p["applied_start"] + p["applied_ticks"] * dt)
            for p in pushes
        ]
        metrics["recovery_time_max"] = None if None in waits else max(waits)
    moved = np.hypot(*(plan.footsteps - nominal.footsteps).T)
    metrics["step_adjustment_max"] = float(moved.max())
    metrics.update(log.extra)

    sim_time = n * dt
    return {
        "scenario": sc.name,
        "path": sc.path,
        "overrides": list(sc.overrides),
        "backend": log.backend,
        "controller": log.controller_params,
        "omega": plan.omega,
        "passed": None,  # filled by evaluate()
        "fell": log.fell,
        "fall_time": log.fall_time,
        "fall_reason": log.fall_reason,
        "fall_cause": log.fall_cause,
        "interrupted": log.interrupted,
        "stopped_early": log.stopped_early,
        "error": None if log.fell else log.error,
        "sim_time": sim_time,
        "wall_time": log.wall_time,
        "realtime_factor": sim_time / log.wall_time if log.wall_time > 0 else None,
        "steps": steps,
        "pushes": pushes,
        "metrics": metrics,
        "robot": dataclasses.asdict(sc.robot_resolved) if log.backend == "mujoco" else None,
        "sensing": sensing_resolved(sc.sensing, dt) if log.backend == "mujoco" else None,
        "stepping": stepping_resolved(sc.stepping),
        "recovery": _recovery_resolved(sc.recovery, log.backend),
        "expect": {"outcome": sc.expect.outcome, **sc.expect.thresholds},
        "failures": [],
    }


def _recovery_resolved(spec, backend: str) -> dict[str, float]:
    """The ``[recovery]`` settings that judged the run's pushes (the point mass has no
    feet: only ``dcm_error``)."""
    settings = dataclasses.asdict(spec)
    return settings if backend == "mujoco" else {"dcm_error": settings["dcm_error"]}


def evaluate(result: dict[str, Any], log: RunLog) -> dict[str, Any]:
    """Check the scenario's expectations; fills ``passed`` and ``failures``."""
    sc = log.scenario
    failures = []
    if log.interrupted:
        failures.append("run interrupted before its end")
    if log.error and not log.fell:
        failures.append(f"run failed at t={(log.ticks - 1) * log.dt:.3f} s: {log.error}")
    expected_fall = sc.expect.outcome == "fall"
    if log.fell and not expected_fall:
        failures.append(f"fell at t={log.fall_time:.3f} s ({log.fall_reason}); expected recover")
    if not log.fell and expected_fall and not log.interrupted:
        failures.append("did not fall; expected fall")
    metrics = result["metrics"]
    for key, bound in sc.expect.thresholds.items():
        metric = "dcm_error_growth" if key == "dcm_error_growth_min" else key
        value = metrics.get(metric)
        if value is None:
            failures.append(f"{metric} unavailable; expected {EXPECT_THRESHOLDS[key]} {bound:g}")
        elif key.endswith("_min") and value < bound:
            failures.append(f"{metric} = {value:.4g} < {bound:g}")
        elif not key.endswith("_min") and value > bound:
            failures.append(f"{metric} = {value:.4g} > {bound:g}")
    result["failures"] = failures
    result["passed"] = not failures
    return result


def junit_xml(results: list[dict[str, Any]]) -> str:
    """JUnit XML for ``check``: one testcase per scenario."""
    suite = ET.Element(
        "testsuite",
        name="biped-dcm scenarios",
        tests=str(len(results)),
        failures=str(sum(1 for r in results if r.get("passed") is False and not r.get("error"))),
        errors=str(sum(1 for r in results if r.get("error"))),
        time=f"{sum(r.get('wall_time') or 0.0 for r in results):.3f}",
    )
    for r in results:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=f"scenarios.{r.get('backend', 'unknown')}",
            name=r.get("scenario", "?"),
            time=f"{r.get('wall_time') or 0.0:.3f}",
        )
        if r.get("error"):
            ET.SubElement(case, "error", message=r["error"]).text = r["error"]
        elif not r.get("passed"):
            msg = "; ".join(r.get("failures", [])) or "failed"
            ET.SubElement(case, "failure", message=msg).text = msg
        props = ET.SubElement(case, "system-out")
        props.text = ", ".join(
            f"{k}={v:.6g}" for k, v in (r.get("metrics") or {}).items() if isinstance(v, float)
        )
    return ET.tostring(suite, encoding="unicode", xml_declaration=True)


# ----------------------------------------------------------------------------- writing


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain and every non-finite float
    made ``None``: what strict JSON (no ``NaN``, no ``Infinity``) can hold."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def results_json(result: dict[str, Any]) -> str:
    """The results dictionary as strict JSON text."""
    return json.dumps(json_safe(result), indent=2, allow_nan=False)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a
    rename: readers see the old file or the whole new one, never part of it.

    Raises:
        OSError: the folder cannot be written or the disk is full (the temporary file
            is removed; ``path`` is untouched).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes it 0600; give it a new file's mode
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: The process's umask, read once at import (reading it means setting it).
_UMASK = _read_umask()
