"""Command line: ``biped-dcm plan | run | check``.

Exit codes: 0 the scenario(s) met their expectations, 1 at least one did not,
2 bad input (the message names the file, the key and what is allowed; also an output
path that cannot be written, found before anything runs), 3 a failure after the input
was validated (an output that could not be written, a set-up the solver could not do,
an internal error; ``check``: a scenario that crashed), 128 + the signal number when
interrupted (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP; the recording and the results up to
that point are still written), 141 (128 + SIGPIPE), quietly, when whatever reads the
standard output went away (``| head``). The CLI parses, calls and prints; no physics here.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from typing import Any

from biped_dcm.cli_output import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    EXIT_RUN_ERROR,
    add_set_argument,
    one_line,
)
from biped_dcm.cli_signals import (
    hold_signals,
    ignore_all,
    install_stop_handlers,
    release_signals,
    restore_handlers,
)
from biped_dcm.errors import BipedDCMError, ScenarioError, UsageError


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="biped-dcm",
        description="DCM-based biped walking and push recovery (Dong et al. 2019).",
    )
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="print the DCM plan of a scenario")
    p.add_argument("scenario")
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    add_set_argument(p)

    r = sub.add_parser("run", help="run one scenario closed loop")
    r.add_argument("scenario")
    g = r.add_mutually_exclusive_group()
    g.add_argument(
        "--rrd",
        metavar="PATH",
        help="Rerun recording to write (default: OUT/NAME.rrd, beside the results)",
    )
    g.add_argument("--no-rrd", action="store_true", help="write no recording")
    r.add_argument(
        "--json",
        metavar="PATH",
        help="results JSON to write, - for stdout (default: OUT/NAME.json)",
    )
    r.add_argument("--out", metavar="DIR", default="out", help="output folder (default: out)")
    r.add_argument(
        "--controller",
        metavar="NAME",
        help="override the scenario's controller: open_loop, end_of_step, tracking",
    )
    r.add_argument("--quiet", action="store_true", help="no progress, no summary")
    add_set_argument(r)

    c = sub.add_parser("check", help="run every scenario found, print a pass/fail table")
    c.add_argument(
        "paths",
        nargs="*",
        default=["scenarios"],
        help="scenario files or folders (default: scenarios)",
    )
    c.add_argument("--junit", metavar="FILE", help="write JUnit XML results")
    c.add_argument(
        "--jobs", "-j", type=int, default=None, help="parallel processes, >= 1 (default: all cores)"
    )
    c.add_argument(
        "--out", metavar="DIR", help="also write each scenario's results JSON and recording here"
    )
    from biped_dcm.scenario import WHOLE_BODY_QP_KEYS

    add_set_argument(
        c,
        help="set a scenario key over every file, VALUE in TOML (e.g. --set "
        "stepping.enabled=true); [robot] and [sensing] keys only on the robot's scenarios, "
        f"the whole-body QP's (robot.{', '.join(WHOLE_BODY_QP_KEYS)}) only at the torque "
        "joint level; repeat for more keys",
    )
    from biped_dcm.sweep.command import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    return ap


def headless() -> None:
    """What the command line runs under: MuJoCo without its OpenGL back ends (nothing
    here renders with MuJoCo; pictures come from Rerun), unless ``MUJOCO_GL`` says
    otherwise. Saves ``import mujoco`` loading GLFW (~50 ms of every run's start). And
    numba without its BLAS probe, which would import SciPy's linear algebra for nothing
    (:func:`biped_dcm.robot.jit.skip_blas_probe`, ~0.25 s)."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    from biped_dcm.robot.jit import skip_blas_probe

    skip_blas_probe()


def main(argv: list[str] | None = None) -> int:
    headless()
    mask = hold_signals()  # `run` releases them once its imports are done
    install_stop_handlers()
    try:
        args = _parser().parse_args(argv)
        if args.command == "plan":
            release_signals()
            return cmd_plan(args)
        if args.command == "run":
            from biped_dcm.cli_run import cmd_run

            return cmd_run(args)
        release_signals()
        if args.command == "sweep":
            from biped_dcm.sweep.command import cmd_sweep

            return cmd_sweep(args)
        from biped_dcm.cli_check import cmd_check

        return cmd_check(args)
    except (ScenarioError, UsageError) as exc:
        print(f"biped-dcm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BipedDCMError as exc:
        print(f"biped-dcm: error: {exc}", file=sys.stderr)
        return EXIT_RUN_ERROR
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        note = getattr(exc, "note", "")
        print(
            f"biped-dcm: interrupted ({signal.Signals(signum).name})"
            + (f" {note}" if note else ""),
            file=sys.stderr,
        )
        return 128 + signum
    except Exception as exc:  # noqa: BLE001 - a bug: one line, not a traceback, unless asked
        if isinstance(exc, BrokenPipeError) and _stdout_closed():
            # Not a bug: the reader of the standard output stopped (`| head`). Quiet,
            # with what a stopped pipeline's writer reports; files written are kept.
            _discard_stdout()
            return 128 + signal.SIGPIPE
        if os.environ.get("BIPED_DCM_DEBUG"):
            raise
        print(
            f"biped-dcm: internal error: {type(exc).__name__}: {one_line(str(exc))} "
            "(set BIPED_DCM_DEBUG=1 for the traceback; please report it)",
            file=sys.stderr,
        )
        return EXIT_RUN_ERROR
    finally:
        release_signals(mask)
        if argv is None:
            # The console script: the process ends now; a signal from here on finds
            # the results written and is ignored (also while the interpreter shuts down).
            ignore_all()
        else:
            restore_handlers()


def _stdout_closed() -> bool:
    """Whether the standard output is a pipe whose reader has gone (``| head`` done):
    writing to it can only fail. Python ignores SIGPIPE, so such a write raises
    BrokenPipeError where a C program would be stopped by the signal."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(event & select.POLLERR for _, event in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll(), no file descriptor
        return False


def _discard_stdout() -> None:
    """Point the standard output at the null device: what is still buffered for the
    reader that went away is dropped instead of failing again at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


# ----------------------------------------------------------------------------- plan


def plan_dict(plan) -> dict[str, Any]:
    """The plan as the ``plan --json`` contract describes it."""
    steps = []
    for k in range(plan.n_steps):
        steps.append(
            {
                "index": k,
                "t_start": plan.step_start(k),
                "t_end": plan.step_end(k),
                "zmp": [float(v) for v in plan.footsteps[k]],
                "dcm_start": [float(v) for v in plan.dcm_at_step_start[k]],
                "com_start": [float(v) for v in plan.com_at_step_start[k]],
            }
        )
    return {
        "omega": plan.omega,
        "step_time": plan.step_time,
        "double_support": plan.double_support,
        "steps": steps,
        "dcm_end": [float(v) for v in plan.dcm_end],
        "com_end": [float(v) for v in plan.com_at_step_start[-1]],
    }


def cmd_plan(args) -> int:
    from biped_dcm.loop import build_plan
    from biped_dcm.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    from biped_dcm.cli_run import plan_or_error

    plan = plan_or_error(scenario, build_plan)
    d = plan_dict(plan)
    if args.json:
        print(json.dumps(d, indent=2))
        return EXIT_OK
    print(
        f"{scenario.name}: omega = {plan.omega:.4f} 1/s, T = {plan.step_time:g} s, "
        f"double support {plan.double_support:g} s"
    )
    print(
        f"{'step':>4} {'t_start':>7} {'zmp x':>8} {'zmp y':>8} {'dcm x':>8} {'dcm y':>8} "
        f"{'com x':>8} {'com y':>8}"
    )
    for s in d["steps"]:
        print(
            f"{s['index']:>4} {s['t_start']:>7.3f} {s['zmp'][0]:>8.4f} {s['zmp'][1]:>8.4f} "
            f"{s['dcm_start'][0]:>8.4f} {s['dcm_start'][1]:>8.4f} "
            f"{s['com_start'][0]:>8.4f} {s['com_start'][1]:>8.4f}"
        )
    print(f"dcm_end = ({d['dcm_end'][0]:.4f}, {d['dcm_end'][1]:.4f})")
    return EXIT_OK


def entry() -> None:
    """The console script: :func:`main`, then the process ends at once.

    Every command has written, flushed and closed (renamed into place) all it writes
    before :func:`main` returns: the results JSON, the recording, a sweep's case file;
    a ``check`` or ``sweep`` has joined its workers. What the interpreter would still
    do is free its modules and objects one by one, about 0.5 s after a robot run (the
    whole process 3.27 against 2.71 s, medians of 7): time a user waits for nothing.
    So flush the standard streams and exit without it."""
    code = main()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (e.g. `| head`): nothing to lose
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
