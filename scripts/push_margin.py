"""How big a push does each controller survive? Bisection on the full robot and on the
point mass, with the sweep's code (``biped-dcm sweep``).

For each controller (end_of_step, tracking) and direction (forward, backward, left,
right) it bisects the impulse of a 0.1 s push at t = 1.55 s in the single support of
the second step of the section-4 walk (the push scenarios' moment; phase 0.4375 of
that single support) and prints the largest impulse survived and the next one tried.
A push is survived when the run does not fall and the push counts as recovered
(``recovered_at`` set: the DCM back within 10 mm of the plan, and from the push on no
stance sole sliding over 10 mm, no loaded sole tilting over 0.1 rad, no swinging foot
taking over 1 N s from the ground, the soles never overlapping; see ``[recovery]`` in
scenarios/README.md). Beside
the robot's it prints the point mass's (LIP backend) margins under the same
controllers, ZMP clamp and push. The robot runs once per state estimator of
``--estimators`` (``[sensing] estimator``: the default ``kinematic_inertial``, closed on
the robot's own noisy, delayed sensors, and ``ground_truth``, MuJoCo's true state), each
a column of its own (``mujoco`` and ``mujoco/ground_truth``). Runs in parallel over the
cores.

``--stepping on`` runs the same with step adjustment (``[stepping] enabled``, its
defaults), ``--stepping both`` with and without side by side; ``--starts`` pushes at
other moments (1.4 and 1.7 s are 40 % and 70 % of the second step).

    python scripts/push_margin.py [--jobs N] [--tolerance 0.25] [--max-impulse 20]
        [--controllers end_of_step tracking] [--directions forward ...]
        [--backends mujoco lip] [--estimators kinematic_inertial ground_truth]
        [--stepping off|on|both] [--starts 1.55 ...]
        [--set TABLE.KEY=VALUE ...] [--check-above N]

``--set`` changes a scenario key for every run (a TOML value, e.g. ``--set
stepping.double_support_min=0.2 robot.cmp_strategy=false``: two of step adjustment's
options off), validated as a scenario
file's would be. ``--check-above N`` runs, after the bisection, the N grid impulses
above each first failure and lists those survived: the bisection takes the margin for
an edge, and one run per grid step need not be monotone.

Every figure printed comes from a simulation run; nothing is extrapolated.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "scenarios" / "push_forward_tracking.toml"
#: Direction name -> push direction [deg] (0 = +x forward, 90 = +y left).
DIRECTIONS = {"forward": 0.0, "backward": 180.0, "left": 90.0, "right": 270.0}
#: On the second step the stance foot is the left one: a push to the left is outward
#: (towards the stance side), one to the right inward (towards the swing side).
CONTROLLERS = ("end_of_step", "tracking")
BACKENDS = ("mujoco", "lip")
#: The robot's estimators ([sensing] estimator); the first is the scenarios' default.
ESTIMATORS = ("kinematic_inertial", "ground_truth")
START = 1.55  # [s]
DURATION = 0.1  # [s]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument(
        "--tolerance",
        type=float,
        default=0.25,
        help="impulse resolution of the bisection [N s]",
    )
    ap.add_argument("--max-impulse", type=float, default=20.0, help="largest impulse tried")
    ap.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS))
    ap.add_argument("--directions", nargs="+", choices=list(DIRECTIONS), default=list(DIRECTIONS))
    ap.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    ap.add_argument(
        "--estimators", nargs="+", choices=ESTIMATORS, default=list(ESTIMATORS),
        help="the robot's state estimators ([sensing] estimator), one column each",
    )  # fmt: skip
    ap.add_argument("--stepping", choices=("off", "on", "both"), default="off")
    ap.add_argument("--starts", nargs="+", type=float, default=[START], help="push starts [s]")
    ap.add_argument(
        "--joint-level",
        choices=("torque", "position"),
        default="torque",
        help="the robot's [robot] joint_level (the point mass has none)",
    )
    ap.add_argument(
        "--check-above", type=int, default=0, metavar="N",
        help="after the bisection, also run the N grid impulses above each first failure "
        "and list those survived (a margin that is not a clean edge)",
    )  # fmt: skip
    ap.add_argument(
        "--set", nargs="+", default=[], metavar="TABLE.KEY=VALUE",
        help="a scenario key for every run, its value in TOML (e.g. robot.cmp_strategy=false)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.check_above < 0:
        print(
            f"push_margin.py: --check-above: must be >= 0 (got {args.check_above})", file=sys.stderr
        )
        return 2
    modes = {"off": [False], "on": [True], "both": [False, True]}[args.stepping]

    from biped_dcm.errors import BipedDCMError
    from biped_dcm.scenario import load_scenario
    from biped_dcm.sweep import Case, SweepSettings, bisect_case
    from biped_dcm.sweep.bisection import survives
    from biped_dcm.sweep.engines import ProcessEngine

    settings = SweepSettings(
        directions=len(args.directions),
        duration=DURATION,
        max_impulse=args.max_impulse,
        resolution=args.tolerance,
    )
    try:
        base = load_scenario(BASE, args.set)
    except BipedDCMError as exc:
        print(f"push_margin.py: {exc}", file=sys.stderr)
        return 2
    ss_start = base.plan.step_time + base.plan.double_support  # second step's single support
    ss_len = base.plan.step_time - base.plan.double_support
    robot = dataclasses.replace(base.robot, joint_level=args.joint_level)
    # Columns: (backend, estimator or None on the point mass, stepping on).
    columns = [
        (b, e, m)
        for b in args.backends
        for e in (args.estimators if b == "mujoco" else (None,))
        for m in modes
    ]
    keys, calls = [], []
    for k in args.controllers:
        for d in args.directions:
            for start in args.starts:
                for b, e, m in columns:
                    sc = dataclasses.replace(base.with_controller(k), backend=b)
                    sc = dataclasses.replace(
                        sc, stepping=dataclasses.replace(sc.stepping, enabled=m)
                    )
                    if e is not None:
                        sc = dataclasses.replace(
                            sc,
                            sensing=dataclasses.replace(sc.sensing, estimator=e),
                            robot=robot,
                        )
                    phase = (start - ss_start) / ss_len
                    keys.append((k, d, start, b, e, m))
                    calls.append((sc, settings, Case(DIRECTIONS[d], phase, start, DURATION)))
    t0 = time.perf_counter()
    stack = "mujoco" if "mujoco" in args.backends else "lip"
    above: dict[tuple, list[float]] = {}
    with ProcessEngine(min(args.jobs, len(calls)), stack) as engine:
        results = {keys[i]: row for i, row in engine.map_unordered(bisect_case, calls)}
        if args.check_above:
            # The bisection takes the margin for an edge; past the first failure, a
            # push may survive again (one run per grid step, not monotone).
            tries, owners = [], []
            for key, (sc, _, case) in zip(keys, calls, strict=True):
                fail = results[key]["impulse_fail"]
                if fail is None:  # survived every push tried: no edge to look past
                    continue
                for i in range(1, args.check_above + 1):
                    impulse = round(fail + i * settings.resolution, 9)
                    if impulse <= args.max_impulse + 1e-9:
                        tries.append((sc, case, impulse, settings.early_stop))
                        owners.append(key)
            for i, out in engine.map_unordered(survives, tries):
                above.setdefault(owners[i], [])
                if out.survived:
                    above[owners[i]].append(out.impulse)
    names = [
        b + ("" if e in (None, ESTIMATORS[0]) else f"/{e}") + (" stepping" if m else "")
        for b, e, m in columns
    ]
    print(
        f"joint level {args.joint_level} (robot); "
        "0.1 s push in the second step of the section-4 walk; survived = no fall and "
        f"recovered; impulses in N s\n"
        f"{'controller':<12} {'direction':<9} "
        + " ".join(f"{n + ' survived':>25} {'not at':>7}" for n in names)
        + f" {'start':>6}  why the smallest push not survived was not"
    )
    for k in args.controllers:
        for d in args.directions:
            for start in args.starts:
                cells, whys = [], []
                for (b, e, m), name in zip(columns, names, strict=True):
                    row = results[(k, d, start, b, e, m)]
                    hi = row["impulse_fail"]
                    cells.append(
                        f"{row['impulse_max']:>25.2f} "
                        + (f"{hi:>7.2f}" if hi is not None else "      -")
                    )
                    whys.append(f"{name}: {row['reason_fail'] or 'survived every push tried'}")
                print(
                    f"{k:<12} {d:<9} " + " ".join(cells) + f" {start:>6.2f}  " + "; ".join(whys),
                    flush=True,
                )
    if args.check_above:
        print(
            f"\nabove each first failure, {args.check_above} grid step(s) more "
            "(one run each): the pushes survived"
        )
        for key in keys:
            if key in above:
                k, d, start, b, e, m = key
                name = names[columns.index((b, e, m))]
                got = " ".join(f"{v:.2f}" for v in sorted(above[key])) or "none"
                print(f"{name:<30} {k:<12} {d:<9} {start:>5.2f}: {got}")
    robot = [(c, n) for c, n in zip(columns, names, strict=True) if c[0] == "mujoco"]
    if robot:
        print(
            "\nrobot, whole run at the largest push survived: stance slip max [mm], "
            "loaded-sole tilt max [rad], swing contact impulse [N s]"
        )
        for (b, e, m), name in robot:
            for k in args.controllers:
                for d in args.directions:
                    mm = results[(k, d, args.starts[0], b, e, m)]["metrics_max"]
                    if mm:
                        print(
                            f"{name:<30} {k:<12} {d:<9} {1000 * mm['stance_slip_max']:>6.1f} "
                            f"{mm['foot_tilt_max']:>6.3f} {mm['swing_contact_impulse']:>6.2f}"
                        )
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
