"""How big a push does each controller survive? Bisection on the full robot and on the
point mass, with the sweep's code (``biped-dcm sweep``).

For each controller (end_of_step, tracking) and direction (forward, backward, left,
right) it bisects the impulse of a 0.1 s push at t = 1.55 s in the single support of
the second step of the section-4 walk (the push scenarios' moment; phase 0.4375 of
that single support) and prints the largest impulse survived and the next one tried.
A push is survived when the run does not fall and the push counts as recovered
(``recovered_at`` set: the DCM back within 10 mm of the plan, and from the push on no
stance sole sliding over 10 mm, no loaded sole tilting over 0.1 rad, no swinging foot
taking over 1 N s from the ground; see ``[recovery]`` in scenarios/README.md). Beside
the robot's it prints the point mass's (LIP backend) margins under the same
controllers, ZMP clamp and push. Runs in parallel over the cores.

    python scripts/push_margin.py [--jobs N] [--tolerance 0.25] [--max-impulse 20]
        [--controllers end_of_step tracking] [--directions forward ...]
        [--backends mujoco lip]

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
CONTROLLERS = ("end_of_step", "tracking")
BACKENDS = ("mujoco", "lip")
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
        "--joint-level",
        choices=("torque", "position"),
        default="torque",
        help="the robot's [robot] joint_level (the point mass has none)",
    )
    args = ap.parse_args(argv)

    from biped_dcm.scenario import load_scenario
    from biped_dcm.sweep import Case, SweepSettings, bisect_case
    from biped_dcm.sweep.engines import ProcessEngine

    settings = SweepSettings(
        directions=len(args.directions),
        duration=DURATION,
        max_impulse=args.max_impulse,
        resolution=args.tolerance,
    )
    base = load_scenario(BASE)
    robot = dataclasses.replace(base.robot, joint_level=args.joint_level)
    keys, calls = [], []
    for k in args.controllers:
        for d in args.directions:
            for b in args.backends:
                sc = dataclasses.replace(base.with_controller(k), backend=b)
                if b == "mujoco":
                    sc = dataclasses.replace(sc, robot=robot)
                keys.append((k, d, b))
                calls.append((sc, settings, Case(DIRECTIONS[d], 0.4375, START, DURATION)))
    t0 = time.perf_counter()
    stack = "mujoco" if "mujoco" in args.backends else "lip"
    with ProcessEngine(min(args.jobs, len(calls)), stack) as engine:
        results = {keys[i]: row for i, row in engine.map_unordered(bisect_case, calls)}
    print(
        f"joint level {args.joint_level} (robot); "
        f"0.1 s push at t = {START} s, single support of step 2; survived = no fall and "
        f"recovered; impulses in N s\n"
        f"{'controller':<12} {'direction':<9} "
        + " ".join(f"{b + ' survived':>16} {'not at':>7}" for b in args.backends)
        + "  why the smallest push not survived was not"
    )
    for k in args.controllers:
        for d in args.directions:
            cells, whys = [], []
            for b in args.backends:
                row = results[(k, d, b)]
                hi = row["impulse_fail"]
                cells.append(
                    f"{row['impulse_max']:>16.2f} "
                    + (f"{hi:>7.2f}" if hi is not None else "      -")
                )
                whys.append(f"{b}: {row['reason_fail'] or 'survived every push tried'}")
            print(f"{k:<12} {d:<9} " + " ".join(cells) + "  " + "; ".join(whys), flush=True)
    if "mujoco" in args.backends:
        print(
            "\nrobot, whole run at the largest push survived: stance slip max [mm], "
            "loaded-sole tilt max [rad], swing contact impulse [N s]"
        )
        for k in args.controllers:
            for d in args.directions:
                m = results[(k, d, "mujoco")]["metrics_max"]
                if m:
                    print(
                        f"{k:<12} {d:<9} {1000 * m['stance_slip_max']:>6.1f} "
                        f"{m['foot_tilt_max']:>6.3f} {m['swing_contact_impulse']:>6.2f}"
                    )
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
