"""How big a push does each controller survive? Bisection on the full robot.

For each controller (end_of_step, tracking) and direction (forward, backward, left,
right) it bisects the force of a 0.1 s push at mid single support of the second step of
the section-4 walk (the push scenarios' moment) between a force that is recovered and
one that makes the robot fall, and prints the largest impulse recovered. Runs in
parallel over the cores.

    python scripts/push_margin.py [--jobs N] [--tolerance 0.25]

Every figure printed comes from a simulation run; nothing is extrapolated.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "scenarios" / "push_forward_tracking.toml"
DIRECTIONS = {
    "forward": (1.0, 0.0),
    "backward": (-1.0, 0.0),
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
}


def survives(
    kind: str, direction: str, force: float, start: float = 1.55, duration: float = 0.1
) -> bool:
    """One run: does the robot recover from this push (no fall until the end)?"""
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.scenario import PushSpec, load_scenario

    sc = load_scenario(BASE).with_controller(kind)
    ux, uy = DIRECTIONS[direction]
    push = PushSpec(start=start, duration=duration, force=(force * ux, force * uy))
    sc = dataclasses.replace(sc, pushes=(push,))
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    return not log.fell


def bisect(kind: str, direction: str, lo: float, hi: float, tol: float) -> tuple[float, float]:
    """Largest recovered and smallest failed force [N] with hi - lo <= tol * 10 N."""
    if not survives(kind, direction, lo):
        return 0.0, lo
    while survives(kind, direction, hi):
        lo, hi = hi, 2 * hi
    while hi - lo > tol * 10.0:
        mid = 0.5 * (lo + hi)
        if survives(kind, direction, mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument(
        "--tolerance",
        type=float,
        default=0.25,
        help="bisection stops when the bracket is this many N s wide",
    )
    args = ap.parse_args(argv)
    cases = [(k, d) for k in ("end_of_step", "tracking") for d in DIRECTIONS]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {
            case: pool.submit(bisect, case[0], case[1], 20.0, 80.0, args.tolerance)
            for case in cases
        }
        print(
            f"{'controller':<12} {'direction':<9} {'recovered':>10} {'fell at':>8}  (0.1 s push "
            "at t = 1.55 s, mid single support of step 2)"
        )
        for (kind, direction), fut in futures.items():
            lo, hi = fut.result()
            print(f"{kind:<12} {direction:<9} {lo * 0.1:>8.2f}Ns {hi * 0.1:>6.2f}Ns", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
