"""``biped-dcm check``: every scenario under the given paths, in parallel worker
processes; a pass/fail table and JUnit XML. Each scenario runs as ``biped-dcm run``
would (:func:`biped_dcm.cli_run.run_one`); a file found invalid is an ``ERROR`` row, a run
that crashed or that a solver failure ended without a fall a ``CRASH`` row."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path
from typing import Any

from biped_dcm import cli_output, cli_run, cli_signals
from biped_dcm.errors import BipedDCMError, RunError, ScenarioError, UsageError


def _check_worker(path: str, out: str | None, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """Run one scenario in a worker process, with the ``--set`` settings that apply to it;
    bad input becomes an ``error`` row (``invalid``), any other failure one too
    (``crashed``), so the rest still run."""
    from biped_dcm.scenario import load_scenario, safe_name

    stem = safe_name(Path(path).stem)
    rrd = str(Path(out) / f"{stem}.rrd") if out else None
    try:
        scenario = load_scenario(path, overrides, where_applicable=True)
        result, _ = cli_run.run_one(path, rrd=rrd, scenario=scenario)
        if out:
            cli_output.write_json(result, str(Path(out) / f"{stem}.json"))
    except ScenarioError as exc:
        return _error_row(path, stem, str(exc), crashed=False)
    except BipedDCMError as exc:
        return _error_row(path, stem, str(exc), crashed=True)
    except Exception as exc:  # noqa: BLE001 - one scenario's crash must not stop the others
        return _error_row(path, stem, f"internal error: {type(exc).__name__}: {exc}", crashed=True)
    return result


def _worker_signals() -> None:
    """In a ``check`` worker: Ctrl-C is the parent's to handle (it stops the workers
    with SIGTERM, which then ends a worker at once)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    cli_signals.release_signals()


def _error_row(path: str, stem: str, message: str, crashed: bool) -> dict[str, Any]:
    message = cli_output.one_line(message, 1000)
    return {
        "scenario": stem,
        "path": path,
        "passed": False,
        "error": message,
        "crashed": crashed,
        "failures": [message],
        "wall_time": 0.0,
        "metrics": {},
    }


def cmd_check(args) -> int:
    """Exit 0 all passed, 1 an expectation failed, 2 a file was invalid, 3 a run crashed
    (the worst of these, in that order)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from biped_dcm.results import junit_xml, write_text_atomic
    from biped_dcm.scenario import find_scenarios

    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs: must be at least 1 (got {args.jobs})")
    paths = [str(p) for p in find_scenarios(args.paths)]
    if not paths:
        raise UsageError(", ".join(args.paths) + ": no scenario files (*.toml) found")
    if args.junit:
        cli_output.check_output_path(args.junit, "--junit")
    if args.out:
        cli_output.check_output_path(
            str(Path(args.out) / "probe.json"), "--out", cli_output.JSON_BYTES
        )
    jobs = args.jobs or (os.cpu_count() or 1)
    jobs = min(jobs, len(paths))
    results: dict[str, dict[str, Any]] = {}
    tty = sys.stderr.isatty()
    overrides = tuple(args.overrides)
    # Loaded here to plan the run and to find bad settings before anything runs (the
    # workers load their own; a bad file becomes its worker's error row).
    scenarios = {p: _load_or_none(p, overrides) for p in paths}
    _check_settings_used(overrides, scenarios)
    robot = any(sc is not None and sc.backend == "mujoco" for sc in scenarios.values())
    if robot:
        cli_run.note_first_compile("mujoco")
    if jobs == 1:
        for i, path in enumerate(paths):
            results[path] = _check_worker(path, args.out, overrides)
            _check_progress(i + 1, len(paths), results[path], tty)
    else:
        _preload(robot)
        with ProcessPoolExecutor(max_workers=jobs, initializer=_worker_signals) as pool:
            # Longest first (robot before point mass) so no worker idles at the end.
            futures = {
                pool.submit(_check_worker, p, args.out, overrides): p
                for p in sorted(paths, key=lambda p: _expected_cost(scenarios[p]), reverse=True)
            }
            try:
                for i, fut in enumerate(as_completed(futures)):
                    path = futures[fut]
                    try:
                        results[path] = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a worker died (killed, OOM)
                        results[path] = _error_row(
                            path,
                            Path(path).stem,
                            f"worker process failed: {type(exc).__name__}: {exc}",
                            crashed=True,
                        )
                    _check_progress(i + 1, len(paths), results[path], tty)
            except KeyboardInterrupt:
                # Stop the workers now rather than after their current scenarios (the
                # executor has no public way to; Python 3.14's terminate_workers does this).
                for proc in list(getattr(pool, "_processes", {}).values()):
                    proc.terminate()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    ordered = [results[p] for p in paths]
    if tty:
        print("\r" + " " * 70 + "\r", end="", file=sys.stderr)
    _print_table(ordered)
    if overrides:
        _print_settings(overrides, ordered)
    if args.junit:
        try:
            write_text_atomic(args.junit, junit_xml(ordered) + "\n")
        except OSError as exc:
            raise RunError(f"cannot write {args.junit}: {exc.strerror or exc}") from None
    if any(cli_run.run_failed(r) for r in ordered):
        return cli_output.EXIT_RUN_ERROR
    if any(r.get("error") for r in ordered):
        return cli_output.EXIT_BAD_INPUT
    return cli_output.EXIT_OK if all(r.get("passed") for r in ordered) else cli_output.EXIT_FAILED


def _preload(robot: bool) -> None:
    """Import the loop and, for ``robot`` scenarios, the robot backend (MuJoCo, Pinocchio)
    and the compiled kernels once, before the worker processes are forked from this one:
    each then starts with them loaded instead of spending ~1.5 s (or, on a first run,
    ~30 s of compiling) doing it itself."""
    import multiprocessing

    if multiprocessing.get_start_method() != "fork":
        return
    import biped_dcm.loop  # noqa: F401
    import biped_dcm.recording.recorder  # noqa: F401

    if robot:
        import biped_dcm.backends.mujoco  # noqa: F401
        from biped_dcm.backends.mujoco_kernels import load_kernels

        load_kernels()


def _load_or_none(path: str, overrides: tuple[str, ...] = ()):
    """The scenario in ``path`` with the settings that apply to it, or ``None`` if the
    file is invalid.

    Raises:
        ScenarioError: a setting is what makes it invalid (bad input for the whole
            check, found before anything runs).
        UsageError: a malformed setting.
    """
    from biped_dcm.scenario import load_scenario

    try:
        return load_scenario(path, overrides, where_applicable=True)
    except ScenarioError as exc:
        if exc.key and exc.key.endswith("(from --set)"):
            raise
        return None
    except UsageError:
        raise
    except BipedDCMError:
        return None


def _check_settings_used(overrides: tuple[str, ...], scenarios: dict[str, Any]) -> None:
    """Raise UsageError for a setting that applies to none of the valid scenarios found
    (a robot table's setting among point-mass scenarios only)."""
    from biped_dcm.scenario import TORQUE_ONLY_KEYS, setting_key

    valid = [sc for sc in scenarios.values() if sc is not None]
    for setting in overrides:
        if valid and not any(setting in sc.overrides for sc in valid):
            key = setting_key(setting)
            where = (
                'a whole-body QP key: robot scenarios at joint_level = "torque" only'
                if key in TORQUE_ONLY_KEYS
                else f'a [{key.split(".")[0]}] table exists only with backend = "mujoco"'
            )
            raise UsageError(
                f"--set {setting}: applies to none of the {len(valid)} scenarios found ({where})"
            )


def _print_settings(overrides: tuple[str, ...], results: list[dict[str, Any]]) -> None:
    """Which scenarios each ``--set`` setting was applied to."""
    ran = [r for r in results if "sim_time" in r]  # not the files found invalid
    for setting in overrides:
        n = sum(1 for r in ran if setting in (r.get("overrides") or ()))
        print(f"--set {setting}: applied to {n} of {len(ran)} scenarios run")


def _expected_cost(sc) -> float:
    """Rough run cost of a scenario (``None``: invalid) for scheduling (robot >> point mass)."""
    if sc is None:
        return 0.0
    sim_time = len(sc.plan.footsteps) * sc.plan.step_time + sc.sim.settle
    return sim_time * (100.0 if sc.backend == "mujoco" else 1.0)


def _check_progress(done: int, total: int, r: dict[str, Any], tty: bool) -> None:
    status = _status(r)
    line = f"[{done}/{total}] {status} {r.get('scenario')}"
    if tty:
        print(f"\r{line:<70}", end="", file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def _status(r: dict[str, Any]) -> str:
    """``CRASH`` (the run raised, or a solver failure ended it without a fall), ``ERROR``
    (invalid input), ``pass`` or ``FAIL``."""
    if cli_run.run_failed(r):
        return "CRASH"
    if r.get("error"):
        return "ERROR"
    return "pass" if r.get("passed") else "FAIL"


def _print_table(results: list[dict[str, Any]]) -> None:
    rows = []
    for r in results:
        m = r.get("metrics") or {}
        status = _status(r).upper()
        ctrl = (r.get("controller") or {}).get("kind", "-")
        fell = "-" if r.get("error") else (f"fell@{r['fall_time']:.2f}s" if r.get("fell") else "no")
        rows.append(
            (
                status,
                r.get("scenario", "?"),
                r.get("backend", "-"),
                ctrl,
                fell,
                cli_output.mm(m.get("dcm_error_max")),
                cli_output.mm(m.get("dcm_error_final")),
                f"{r.get('wall_time') or 0:.1f}s",
            )
        )
    head = (
        "result",
        "scenario",
        "backend",
        "controller",
        "fall",
        "DCM err max",
        "DCM err final",
        "wall",
    )
    widths = [max(len(str(x[i])) for x in [head, *rows]) for i in range(len(head))]
    for row in [head, *rows]:
        print("  ".join(str(v).ljust(w) for v, w in zip(row, widths, strict=True)))
    for r in results:
        for f in r.get("failures", []):
            print(f"{r.get('scenario')}: {f}")
    n_pass = sum(1 for r in results if r.get("passed"))
    print(f"{n_pass}/{len(results)} scenarios passed")
