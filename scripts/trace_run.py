"""Trace one robot run tick by tick over a stretch of time: the support the gait has,
what each sole carries and how far it slides or tilts (MuJoCo's true state, as the judge
reads it), where the COM is against the walking height, and, in between, the run's events
(steps, pushes, the step adjustment's decisions, a fall).

For looking at what happens at the edge of a push margin: ``scripts/push_margin.py`` says
which impulse is first lost and to what; this shows the motion that loses it, e.g. the
tracking controller's 6.5 N s outward push at 40 % of the second step with step
adjustment::

    python scripts/trace_run.py scenarios/push_forward_tracking.toml \\
        --push 1.4 0.1 90 6.5 --set stepping.enabled=true --from 1.7 --to 2.1 --every 10

``--push START DURATION DIRECTION IMPULSE`` replaces the scenario's pushes by one push on
the whole-body COM (direction in degrees, 0 = +x forward, 90 = +y left; impulse in N s);
``--set`` sets scenario keys as ``biped-dcm run --set`` does (several after one flag).
The run is not recorded and writes nothing. Columns, for the tick that starts at ``t``
[s]: the stance feet the gait had; ``fz`` the soles' vertical forces in its step (left,
right) [N]; ``slip`` the largest stance-sole slide since it landed [mm] and ``tilt`` the
largest loaded-sole tilt [rad], as the judge found them; after the step, the true COM
(x, y, z) [m]; the estimated COM height [m] and ``dcm err``, the true DCM's distance from
the plan in force [mm], of its start. Every figure comes from the simulation.
"""

from __future__ import annotations

import argparse
import math
import sys


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", help="a robot scenario (.toml)")
    ap.add_argument(
        "--push", nargs=4, type=float, metavar=("START", "DURATION", "DIRECTION", "IMPULSE"),
        help="replace the scenario's pushes by this one: start [s], duration [s], "
        "direction [deg, 0 = +x, 90 = +y], impulse [N s]",
    )  # fmt: skip
    ap.add_argument(
        "--set", nargs="+", default=[], metavar="TABLE.KEY=VALUE",
        help="scenario keys, values in TOML (e.g. stepping.enabled=true)",
    )  # fmt: skip
    ap.add_argument("--from", dest="t0", type=float, default=0.0, help="first time shown [s]")
    ap.add_argument("--to", dest="t1", type=float, default=math.inf, help="last time shown [s]")
    ap.add_argument("--every", type=int, default=1, help="show every N-th tick (events all)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.every < 1:
        print(f"trace_run.py: --every must be >= 1, got {args.every}", file=sys.stderr)
        return 2
    from biped_dcm.cli import headless

    headless()
    from biped_dcm.errors import BipedDCMError
    from biped_dcm.loop import build_plan, make_backend, n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.scenario import load_scenario
    from biped_dcm.sweep.cases import Case, pushed

    try:
        scenario = load_scenario(args.scenario, args.set)
    except BipedDCMError as exc:
        print(f"trace_run.py: {exc}", file=sys.stderr)
        return 2
    if scenario.backend != "mujoco":
        print(f"trace_run.py: {args.scenario}: a robot scenario is needed (backend "
              f'"mujoco"), this one is {scenario.backend!r}', file=sys.stderr)  # fmt: skip
        return 2
    n = n_ticks_for(scenario)
    if args.push is not None:
        start, duration, direction, impulse = args.push
        if not (start >= 0.0 and duration > 0.0 and start < n * scenario.sim.dt) or not (
            math.isfinite(direction) and math.isfinite(impulse) and math.isfinite(duration)
        ):
            print(
                f"trace_run.py: --push: start {start} s must be in [0, {n * scenario.sim.dt:g}),"
                f" duration {duration} s > 0, direction {direction} and impulse {impulse}"
                " finite",
                file=sys.stderr,
            )
            return 2
        case = Case(direction_deg=direction, phase=0.0, push_start=start, duration=duration)
        scenario = pushed(scenario, case, impulse)  # as push_margin.py's and the sweeps'

    events: list[tuple[float, str]] = []

    class EventsOnly(NullRecorder):
        def event(self, t, text, level="INFO"):
            events.append((float(t), f"{level}: {text}"))

    rows: list[tuple[float, str]] = []

    def watch(log, backend) -> None:
        k = log.ticks - 1  # the tick just run
        t = k * scenario.sim.dt
        if not (args.t0 <= t <= args.t1) or k % args.every:
            return None
        fz = backend.sensors.contacts.foot_fz
        com = backend.data.subtree_com[backend.pelvis]
        true = backend.truth()
        ref = log.plan.dcm(t)
        err = 1e3 * math.hypot(true.dcm[0] - ref[0], true.dcm[1] - ref[1])
        stance = ",".join(backend.phase.current.stance)
        rows.append((
            t,
            f"{t:7.3f}  {stance:11s} {fz[0]:6.0f} {fz[1]:6.0f} {1e3 * backend.judge.slip[-1]:6.1f}"
            f" {backend.judge.tilt[-1]:6.3f}  {com[0]:6.3f} {com[1]:6.3f} {com[2]:6.3f}"
            f"  {backend.estimate.com[2]:6.3f} {err:8.1f}",
        ))  # fmt: skip
        return None

    plan = build_plan(scenario)
    backend = make_backend(scenario, plan)
    log = run_scenario(scenario, EventsOnly(n, scenario.sim.dt), backend=backend, stop_when=watch)
    print(f"{scenario.name}: {scenario.controller.kind}, pushes {list(scenario.pushes)}")
    print(
        f"{'t':>7s}  {'stance':11s} {'fz L':>6s} {'fz R':>6s} {'slip':>6s} {'tilt':>6s}"
        f"  {'com x':>6s} {'com y':>6s} {'com z':>6s}  {'est z':>6s} {'dcm err':>8s}"
    )
    shown = [(t, text) for t, text in events if args.t0 <= t <= args.t1]
    for _, text in sorted(rows + [(t, f"  -- {text}") for t, text in shown], key=lambda r: r[0]):
        print(text)
    if log.fell:
        print(f"fell at {log.fall_time:.3f} s ({log.fall_cause}): {log.fall_reason}")
    elif log.error:
        print(f"ended by a solver failure: {log.error}")
    else:
        print(f"no fall; {log.ticks * scenario.sim.dt:.3f} s simulated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
