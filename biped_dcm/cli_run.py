"""``biped-dcm run``: one scenario, closed loop, its results JSON and recording; also
:func:`run_one`, which ``check`` and the tests use."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from biped_dcm.cli_output import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_RUN_ERROR,
    JSON_BYTES,
    RRD_BYTES_PER_TICK,
    check_output_path,
    mm,
    one_line,
    write_json,
)
from biped_dcm.cli_signals import release_signals
from biped_dcm.errors import BipedDCMError, RunError, ScenarioError, UsageError


def plan_or_error(scenario, build_plan):
    from biped_dcm.errors import PlanError

    try:
        return build_plan(scenario)
    except PlanError as exc:
        raise ScenarioError(scenario.path, "plan", str(exc)) from None


def run_one(
    path: str,
    controller: str | None = None,
    rrd: str | None = None,
    progress=None,
    scenario=None,
) -> tuple[dict[str, Any], Any]:
    """Load (unless ``scenario`` is given), run, summarise and evaluate one scenario.

    Returns (results, log).

    Raises:
        ScenarioError: bad input, before anything is written.
        RunError: the run could not be done (e.g. the robot's set-up failed).
        KeyboardInterrupt: the run was stopped; ``exc.results`` holds the results of
            what ran (an empty run if it stopped during the set-up) and the recording
            is closed.
    """
    from biped_dcm.loop import build_plan, check_for_backend, n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.results import evaluate, summarize
    from biped_dcm.scenario import load_scenario

    if scenario is None:
        scenario = load_scenario(path)
        if controller is not None:
            scenario = scenario.with_controller(controller)
    plan_or_error(scenario, build_plan)  # bad plans are bad input, before any file is made
    check_for_backend(scenario)  # so is a push on a body the robot does not have
    n = n_ticks_for(scenario)
    recorder = None
    try:
        if rrd is None:
            recorder = NullRecorder(n, scenario.sim.dt)
        else:
            from biped_dcm.recording import Recorder
            from biped_dcm.recording.writer_process import take

            # Rerun in its own process if `run` started one (take), else in this one.
            recorder = Recorder(rrd, n, scenario.sim.dt, writer=take())
            recorder.use_standard_layout(extra_3d=scenario.backend == "mujoco")
        log = run_scenario(scenario, recorder, progress=progress)
    except KeyboardInterrupt as exc:
        log = getattr(exc, "run_log", None)
        if log is None:  # stopped before the loop ran (imports, kernels, weight shift)
            from biped_dcm.loop import unstarted_log

            log = unstarted_log(scenario, interrupted=True)
        exc.results = evaluate(summarize(log), log)
        exc.results["recording"] = _close_recorder(recorder, log.ticks)
        raise
    except ScenarioError:
        _abort_recorder(recorder)
        raise
    except BipedDCMError as exc:
        _abort_recorder(recorder)
        raise RunError(f"{scenario.path}: the run could not be done: {exc}") from None
    except OSError as exc:
        _abort_recorder(recorder)
        raise RunError(f"{scenario.path}: {exc.strerror or exc}") from None
    result = evaluate(summarize(log), log)
    result["recording"] = _close_recorder(recorder, log.ticks)
    return result, log


def _close_recorder(recorder, ticks: int) -> str | None:
    """Close the recording (idempotent); its path, or ``None`` if there is none."""
    if recorder is None or not recorder.enabled:
        return None
    try:
        recorder.close(ticks)
    except OSError as exc:
        raise RunError(f"cannot write the recording {recorder.path}: {exc}") from None
    return str(recorder.path)


def _abort_recorder(recorder) -> None:
    if recorder is not None:
        recorder.abort()


def cmd_run(args) -> int:
    from biped_dcm.scenario import CONTROLLER_KINDS, load_scenario

    if args.controller is not None and args.controller not in CONTROLLER_KINDS:
        raise UsageError(
            f"--controller: unknown controller {args.controller!r}; allowed: "
            + ", ".join(CONTROLLER_KINDS)
        )

    scenario = load_scenario(args.scenario, args.overrides)  # validate before any file
    if args.controller is not None:
        scenario = scenario.with_controller(args.controller)
    stem = scenario.name + (f"-{args.controller}" if args.controller else "")
    out = Path(args.out)
    rrd = None if args.no_rrd else (args.rrd or str(out / f"{stem}.rrd"))
    json_dest = args.json or str(out / f"{stem}.json")
    show = not args.quiet and sys.stderr.isatty()

    def progress(t: float, total: float) -> None:
        if show:
            print(f"\r  t = {t:6.2f} / {total:.2f} s", end="", file=sys.stderr, flush=True)

    if rrd is not None:
        # Rerun is imported, and the recording written, by a process of its own, started
        # now so that its import overlaps this one's (biped_dcm.recording.writer_process).
        from biped_dcm.recording.writer_process import prestart

        prestart()
    # Everything the run imports, while the stop signals are held (see hold_signals).
    import biped_dcm.results  # noqa: F401
    from biped_dcm.loop import build_plan, check_for_backend, n_ticks_for

    if rrd is not None:
        import biped_dcm.recording  # noqa: F401
    if scenario.backend == "mujoco":
        import biped_dcm.backends.mujoco  # noqa: F401
    try:
        release_signals()
        plan_or_error(scenario, build_plan)
        check_for_backend(scenario)
        ticks = n_ticks_for(scenario)
        if json_dest != "-":
            check_output_path(json_dest, "--json" if args.json else "--out", JSON_BYTES)
        if rrd is not None:
            per_tick = RRD_BYTES_PER_TICK.get(scenario.backend, 1500)
            need = JSON_BYTES + per_tick * ticks
            check_output_path(rrd, "--rrd" if args.rrd else "--out", need)
        if (
            rrd is not None
            and json_dest != "-"
            and Path(rrd).resolve() == Path(json_dest).resolve()
        ):
            raise UsageError(f"--rrd {rrd}: the same file as the results JSON")
        if not args.quiet:
            note_first_compile(scenario.backend)
        result, _ = run_one(args.scenario, scenario=scenario, rrd=rrd, progress=progress)
    except KeyboardInterrupt as exc:
        exc.note = save_interrupted(exc, scenario, json_dest, rrd)
        if show:
            print(file=sys.stderr)
        raise
    if show:
        print("\r" + " " * 40 + "\r", end="", file=sys.stderr)
    write_json(result, json_dest)
    if not args.quiet:
        print_summary(result, json_dest, result.get("recording"))
    if run_failed(result):
        # One line on stderr, as every other failure after validation (exit 3); the
        # summary above (stdout) and the results JSON keep the rest.
        error = result.get("error") or "the run crashed"
        print(f"biped-dcm: error: {scenario.path}: run failed: {one_line(error)}", file=sys.stderr)
        return EXIT_RUN_ERROR
    return EXIT_OK if result["passed"] else EXIT_FAILED


def run_failed(r: dict[str, Any]) -> bool:
    """A run that crashed, or that a solver failure ended without a fall (its results'
    ``error``); not a file found invalid."""
    return bool(r.get("crashed") or (r.get("error") and "sim_time" in r))


def save_interrupted(exc: KeyboardInterrupt, scenario, json_dest: str, rrd: str | None) -> str:
    """Write the results of an interrupted run; what to tell the user."""
    partial = getattr(exc, "results", None)
    if partial is None:  # stopped before run_one had set anything up
        from biped_dcm.loop import unstarted_log
        from biped_dcm.results import evaluate, summarize

        log = unstarted_log(scenario, interrupted=True)
        partial = evaluate(summarize(log), log)
        partial["recording"] = None
    if rrd is not None and partial.get("recording") is None:
        # Stopped before the recording was opened: leave an (empty) readable one all the same.
        try:
            from biped_dcm.recording import Recorder

            Recorder(rrd, 0, scenario.sim.dt).close(0)
            partial["recording"] = rrd
        except OSError:
            pass
    try:
        write_json(partial, json_dest)
    except RunError as err:
        return f"at t={partial['sim_time']:.3f} s; {err}"
    rec = partial.get("recording")
    where = "stdout" if json_dest == "-" else json_dest
    return f"at t={partial['sim_time']:.3f} s; partial results in {where}" + (
        f", recording in {rec}" if rec else ""
    )


def print_summary(r: dict[str, Any], json_dest: str | None, rrd: str | None) -> None:
    out = sys.stderr if json_dest == "-" else sys.stdout
    m = r["metrics"]
    status = "PASS" if r["passed"] else "FAIL"
    if r.get("error"):
        outcome = f"ERROR: run failed: {r['error']}"
    elif r["fell"]:
        outcome = f"FELL at t={r['fall_time']:.3f} s ({r['fall_reason']})"
    else:
        outcome = "no fall"
    print(
        f"{status} {r['scenario']} [{r['backend']}, {r['controller']['kind']}]: "
        + outcome
        + f"; {r['sim_time']:.2f} s simulated in {r['wall_time']:.2f} s "
        f"({r['realtime_factor']:.1f}x real time)",
        file=out,
    )
    print(
        f"  DCM error: max {mm(m['dcm_error_max'])}, final {mm(m['dcm_error_final'])}, "
        f"RMS {mm(m['dcm_error_rms'])}; ZMP saturated {m['zmp_saturated_ticks']} ticks",
        file=out,
    )
    for p in r["pushes"]:
        rec = (
            f"not recovered ({p.get('recovery_violation')})"
            if p["recovered_at"] is None
            else f"recovered at {p['recovered_at']:.3f} s"
        )
        print(
            f"  push {p['index']}: {p['impulse_norm']:.2f} N s at t={p['start']:g} s, "
            f"peak DCM error {mm(p['dcm_error_peak'])}, {rec}",
            file=out,
        )
    if r["stepping"]["enabled"]:
        print_steps(r, out)
    for f in r["failures"]:
        print(f"  expectation failed: {f}", file=out)
    where = [x for x in (json_dest if json_dest != "-" else None, rrd) if x]
    if where:
        print("  wrote " + ", ".join(where), file=out)


def print_steps(r: dict[str, Any], out) -> None:
    """The step adjustment's line and, per step it moved or re-timed, where and how."""
    m = r["metrics"]
    changes = []
    planned_start = 0.0
    for s in r["steps"]:
        (x0, y0), (x1, y1) = s["footprint"], s["footprint_adapted"]
        shift = math.hypot(x1 - x0, y1 - y0)
        longer = (s["t_end"] - s["t_start"]) - (s["t_end_planned"] - planned_start)
        planned_start = s["t_end_planned"]
        what = []
        if shift >= 5e-4:
            what.append(f"footprint {mm(shift)} off, at ({x1:.3f}, {y1:.3f}) m")
        if abs(longer) >= 5e-4:
            what.append(f"{1e3 * abs(longer):.0f} ms {'longer' if longer > 0 else 'shorter'}")
        if what:
            changes.append(f"step {s['index']}: " + ", ".join(what))
    print(
        f"  step adjustment: {m['stepping_solves']} decisions"
        + (
            f", a footprint moved {mm(m['step_adjustment_max'])} at most"
            if changes
            else "; nothing moved"
        ),
        file=out,
    )
    for line in changes:
        print(f"    {line}", file=out)


def note_first_compile(backend: str) -> None:
    """Say so when a robot run is about to compile the loop's kernels (~30 s, once)."""
    if backend != "mujoco":
        return
    from biped_dcm.robot.jit import kernels_cached

    if not kernels_cached():
        print(
            "biped-dcm: compiling the robot loop's numba kernels (first run after installing "
            "or updating: ~30 s; cached afterwards)",
            file=sys.stderr,
            flush=True,
        )
