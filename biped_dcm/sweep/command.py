"""``biped-dcm sweep``: the push envelope of a scenario, per direction and phase.

The CLI hands its parsed arguments to :func:`cmd_sweep`; everything the sweep does is
here and in its sibling modules.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from biped_dcm.cli_output import add_set_argument
from biped_dcm.errors import RunError, UsageError
from biped_dcm.sweep.bisection import bisect_case
from biped_dcm.sweep.cases import SweepSettings, make_cases, single_support


def add_parser(sub) -> None:
    """The ``sweep`` subcommand's arguments."""
    s = sub.add_parser(
        "sweep",
        help="bisect the largest push survived per direction and phase (the push map)",
        description="For each push direction and moment of single support, bisect the "
        "largest impulse the scenario survives (no fall, recovered by its [recovery] "
        "criterion). The scenario's own pushes are replaced; all else is the scenario's.",
    )
    s.add_argument("scenario")
    s.add_argument(
        "--directions", type=int, default=8, help="evenly spaced, 0 deg = +x (default 8)"
    )
    s.add_argument(
        "--phases",
        default="0.5",
        help="comma-separated fractions of the step's single support, in [0, 1) (default 0.5)",
    )
    s.add_argument(
        "--step", type=int, default=1, help="0-based step whose single support is pushed (1)"
    )
    s.add_argument("--duration", type=float, default=0.1, help="push duration [s] (0.1)")
    s.add_argument("--max-impulse", type=float, default=20.0, help="largest impulse [N s] (20)")
    s.add_argument("--resolution", type=float, default=0.25, help="impulse grid [N s] (0.25)")
    s.add_argument(
        "--jobs", "-j", type=int, default=None, help="worker processes, >= 1 (default: all cores)"
    )
    s.add_argument("--engine", default="process", help="process (default) or dask")
    s.add_argument(
        "--scheduler", metavar="ADDRESS", help="dask scheduler to join (default: a LocalCluster)"
    )
    s.add_argument(
        "--json", metavar="PATH", help="results JSON, - for stdout (default OUT/NAME-sweep.json)"
    )
    s.add_argument("--out", metavar="DIR", default="out", help="output folder (default: out)")
    s.add_argument("--resume", action="store_true", help="skip the cases in OUT/NAME-sweep.jsonl")
    s.add_argument("--no-rrd", action="store_true", help="write no map recording")
    s.add_argument(
        "--no-early-stop",
        action="store_true",
        help="run every run to its end (default: stop once its push is decided)",
    )
    s.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    add_set_argument(s)


def _phases(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise UsageError(
            f"--phases {text!r}: expected comma-separated numbers in [0, 1), e.g. 0.25,0.5"
        ) from None
    return values


def settings_from(args) -> SweepSettings:
    """Validated :class:`SweepSettings` from the parsed arguments."""
    return SweepSettings(
        directions=args.directions,
        phases=_phases(args.phases),
        step=args.step,
        duration=args.duration,
        max_impulse=args.max_impulse,
        resolution=args.resolution,
        early_stop=not args.no_early_stop,
    )


class Progress:
    """Runs done / total and an ETA on stderr (a bar on a terminal, lines otherwise)."""

    def __init__(self, total_runs: int, quiet: bool) -> None:
        self.total = total_runs
        self.done = 0
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def update(self, runs: int, remaining_estimate: int, text: str) -> None:
        self.done += runs
        self.total = self.done + remaining_estimate
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done * remaining_estimate if self.done else math.nan
        frac = self.done / max(self.total, 1)
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        eta_text = f"ETA {eta:.0f} s" if remaining_estimate else f"{elapsed:.0f} s"
        line = f"[{bar}] runs {self.done}/{self.total}  {eta_text}  {text}"
        if self.tty:
            print("\r" + line[:120].ljust(120), end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty and not self.quiet:
            print(file=sys.stderr)


def print_table(rows: list[dict[str, Any]]) -> None:
    """The margins, one line per case."""
    print(
        f"{'phase':>5} {'push at':>7} {'dir':>6} {'survived':>9} {'fails at':>9} "
        f"{'runs':>4}  reasons (N s; fails at - : the top of the grid survived)"
    )
    for r in rows:
        fail = f"{r['impulse_fail']:>9.2f}" if r["impulse_fail"] is not None else f"{'-':>9}"
        print(
            f"{r['phase']:>5.2f} {r['push_start']:>7.3f} {r['direction_deg']:>6.1f} "
            f"{r['impulse_max']:>9.2f} {fail} {r['runs']:>4}  {', '.join(r['fail_reasons'])}"
        )


def cmd_sweep(args) -> int:
    """Run the sweep the arguments describe; 0 once every case is done."""
    # Imported here, not with the module: every `biped-dcm` command builds the sweep's
    # parser, and a `run` needs neither the engines (multiprocessing) nor the store.
    from biped_dcm.loop import build_plan
    from biped_dcm.scenario import load_scenario
    from biped_dcm.sweep.engines import ENGINES, make_engine
    from biped_dcm.sweep.store import CaseLog

    settings = settings_from(args)
    if args.engine not in ENGINES:
        raise UsageError(f"--engine must be one of {', '.join(ENGINES)}, got {args.engine!r}")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs: must be at least 1 (got {args.jobs})")
    jobs = args.jobs or os.cpu_count() or 1
    scenario = load_scenario(args.scenario, args.overrides)
    cases = make_cases(scenario, settings)
    plan = build_plan(scenario)
    t0, t1 = single_support(scenario, settings.step)

    out = Path(args.out)
    resolved = scenario.resolved()
    resolved.pop("pushes")
    header = {"scenario": resolved, "settings": settings.as_dict()}
    from biped_dcm.cli_output import check_output_path

    json_dest = args.json or str(out / f"{scenario.name}-sweep.json")
    rrd = None if args.no_rrd else out / f"{scenario.name}-sweep.rrd"
    for dest, what in [(out / f"{scenario.name}-sweep.jsonl", "--out"), (json_dest, "--json")]:
        if dest != "-":
            check_output_path(str(dest), what)
    if rrd is not None:
        check_output_path(str(rrd), "--out")
    case_log = CaseLog(out / f"{scenario.name}-sweep.jsonl", header)
    done_rows = case_log.load() if args.resume else []
    by_key = {(r["direction_deg"], r["phase"]): r for r in done_rows}
    todo = [c for c in cases if c.key not in by_key]
    case_log.start([by_key[c.key] for c in cases if c.key in by_key])

    per_case = settings.runs_per_case
    progress = Progress(len(todo) * per_case, args.quiet)
    if done_rows and not args.quiet:
        print(f"resuming: {len(cases) - len(todo)} of {len(cases)} cases done", file=sys.stderr)
    wall0 = time.perf_counter()
    if todo:
        engine = make_engine(args.engine, min(jobs, len(todo)), scenario.backend, args.scheduler)
        remaining = len(todo)
        try:
            with engine:
                calls = [(scenario, settings, c) for c in todo]
                for _, row in engine.map_unordered(bisect_case, calls):
                    try:
                        case_log.append(row)
                    except OSError as exc:
                        raise RunError(
                            f"cannot append to {case_log.path}: {exc.strerror or exc}"
                        ) from None
                    by_key[(row["direction_deg"], row["phase"])] = row
                    remaining -= 1
                    progress.update(
                        row["runs"],
                        remaining * per_case,
                        f"{row['direction_deg']:g} deg @ {row['phase']:g}: "
                        f"{row['impulse_max']:g} N s",
                    )
        except KeyboardInterrupt:
            progress.close()
            print(
                f"sweep interrupted: {len(cases) - remaining} of {len(cases)} cases are in "
                f"{case_log.path}; --resume continues",
                file=sys.stderr,
            )
            raise
        progress.close()
    rows = [by_key[c.key] for c in cases]
    stance = [float(v) for v in plan.footsteps[settings.step]]
    result = {
        "name": scenario.name,
        "scenario": scenario.path,
        "backend": scenario.backend,
        "controller": scenario.controller.kind,
        "settings": {
            **settings.as_dict(),
            "single_support": [t0, t1],
            "stance_foot": stance,
            "criterion": "no fall and recovered_at set ([recovery] of the scenario)",
        },
        "scenario_resolved": resolved,
        "cases": rows,
        "runs": sum(r["runs"] for r in rows),
        "engine": engine_name(args),
        "jobs": jobs,
        "wall_time": time.perf_counter() - wall0,
    }
    from biped_dcm.results import results_json, write_text_atomic

    text = results_json(result)
    if json_dest == "-":
        print(text)
    else:
        try:
            write_text_atomic(json_dest, text + "\n")
        except OSError as exc:
            raise RunError(f"cannot write the results {json_dest}: {exc.strerror or exc}") from None
    if rrd is not None:
        from biped_dcm.recording.sweep_map import write_sweep_map

        try:
            write_sweep_map(rrd, scenario, result)
        except OSError as exc:
            raise RunError(f"cannot write the recording {rrd}: {exc.strerror or exc}") from None
    if not args.quiet and args.json != "-":
        print_table(rows)
    return 0


def engine_name(args) -> str:
    return args.engine + (f" ({args.scheduler})" if args.scheduler else "")
