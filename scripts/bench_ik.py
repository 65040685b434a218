"""Benchmark the whole-body IK: microseconds per warm-started tick along a 1 kHz walk.

The walking reference is the section-4 plan in the robot's frame (footprints (0,-0.15),
(0.3,0.15), (0.6,-0.15), (0.9,0.15), (1.2,-0.15), T = 1 s, COM from
:class:`~biped_dcm.planner.DcmPlan` at 0.57 m): in step k the foot on footprint k is limb
1 and the other foot swings from its previous footprint (step 0: beside the first one) to
footprint k+1 (last step: beside the last footprint) on a
:class:`~biped_dcm.swing.SwingTrajectory`; the stance switches at the step boundaries.
All targets are built before timing; only the solver is timed, one ``perf_counter`` pair
per tick: :meth:`WholeBodyIK.solve_trusted` (the closed loop's 1 kHz path, targets as
arrays, as ``backends/mujoco.py`` passes them) and :meth:`WholeBodyIK.solve` (plus the
checks of ``q_init``). Each repetition replays the whole walk from the same converged start;
one untimed replay first (the compiled kernels' one-time load or compilation). Prints
figures only; writes nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import pinocchio as pin

from biped_dcm.planner import DcmPlan
from biped_dcm.robot.ik import IKTargets, WholeBodyIK
from biped_dcm.robot.model import robot_model
from biped_dcm.swing import SwingTrajectory

GRAVITY = 9.81
FOOTPRINTS = np.array([(0.0, 0.0), (0.3, 0.3), (0.6, 0.0), (0.9, 0.3), (1.2, 0.0)]) - (0, 0.15)


def walking_targets(step_time: float, com_height: float, dt: float) -> list[IKTargets]:
    """The per-tick IK targets of the whole walk."""
    plan = DcmPlan(FOOTPRINTS, step_time=step_time, omega=math.sqrt(GRAVITY / com_height))
    n = len(FOOTPRINTS)
    targets = []
    for k in range(n):
        stance = "right" if FOOTPRINTS[k, 1] < 0 else "left"
        start = FOOTPRINTS[k - 1] if k > 0 else FOOTPRINTS[0] * (1, -1)
        end = FOOTPRINTS[k + 1] if k + 1 < n else FOOTPRINTS[k] * (1, -1)
        swing = SwingTrajectory([*start, 0.0], [*end, 0.0], k * step_time, step_time, 0.05)
        stance_sole = pin.SE3(np.eye(3), np.array([*FOOTPRINTS[k], 0.0]))
        for i in range(int(round(step_time / dt))):
            t = k * step_time + i * dt
            com = np.array([*plan.com(t), com_height])
            sole = pin.SE3(np.eye(3), swing.sample(t).position)
            targets.append(IKTargets(stance, stance_sole, com, sole))
    return targets


def replay(ik: WholeBodyIK, targets: list[IKTargets], q_start: np.ndarray, trusted: bool):
    """``(us per tick, iterations per tick)`` of one replay of the walk."""
    times, iterations = [], []
    q = q_start
    if trusted:
        args = [
            (
                t.stance,
                t.stance_sole.rotation.copy(),
                t.stance_sole.translation.copy(),
                t.com,
                t.swing_sole.rotation.copy(),
                t.swing_sole.translation.copy(),
            )
            for t in targets
        ]
        for a in args:
            t0 = time.perf_counter()
            res = ik.solve_trusted(*a, q)
            times.append(time.perf_counter() - t0)
            iterations.append(res.iterations)
            q = res.q
    else:
        for t in targets:
            t0 = time.perf_counter()
            res = ik.solve(t, q)
            times.append(time.perf_counter() - t0)
            iterations.append(res.iterations)
            q = res.q
    return np.array(times) * 1e6, np.array(iterations)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repetitions", type=int, default=5, help="replays of the walk")
    parser.add_argument("--step-time", type=float, default=1.0, help="T [s]")
    parser.add_argument("--com-height", type=float, default=0.57, help="z_c [m]")
    parser.add_argument("--dt", type=float, default=1e-3, help="tick [s]")
    args = parser.parse_args(argv)

    robot = robot_model()
    ik = WholeBodyIK(robot)
    targets = walking_targets(args.step_time, args.com_height, args.dt)
    q_start = ik.solve(targets[0], robot.q_stand).q

    figures = {}
    for trusted in (True, False):
        replay(ik, targets, q_start, trusted)  # untimed
        runs = [replay(ik, targets, q_start, trusted) for _ in range(args.repetitions)]
        figures[trusted] = tuple(np.concatenate(x) for x in zip(*runs, strict=True))
    t0 = time.perf_counter()
    for t in targets[:1000]:
        IKTargets(t.stance, t.stance_sole, t.com, t.swing_sole)
    build_us = (time.perf_counter() - t0) * 1e3

    print(
        f"{len(targets)} ticks x {args.repetitions} repetitions "
        f"({len(FOOTPRINTS)} steps, T = {args.step_time} s, dt = {args.dt * 1e3:g} ms)"
    )
    for trusted, label in ((True, "solve_trusted"), (False, "solve")):
        us, its = figures[trusted]
        moved = its > 0
        print(f"{label}:")
        print(
            f"  us per tick:       median {np.median(us):.1f}, p90 {np.percentile(us, 90):.1f}, "
            f"max {us.max():.1f}"
        )
        print(
            f"  iterations / tick: median {np.median(its):.0f}, max {its.max()}, "
            f"histogram {np.bincount(its).tolist()}"
        )
        print(
            f"  us per iteration:  {np.median(us[moved] / its[moved]):.1f} (median of tick time"
            " / iterations; includes the final convergence check)"
        )
    print(f"us per IKTargets construction (not in the figures above): {build_us:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
