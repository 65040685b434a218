"""How much sensor latency and noise does each controller walk with? Bisection on the robot.

For each controller (end_of_step, tracking) it runs the section-4 walk
(``scenarios/walk_section4_tracking.toml`` under that controller, or the scenario given)
closed on the kinematic-inertial estimator, and bisects, one at a time with the other at
its default:

* ``[sensing] latency`` over whole ticks from 0 to ``--max-latency`` [s];
* ``[sensing] noise_scale`` over multiples of ``--noise-resolution`` from 0 to
  ``--max-noise``.

A run *walks* when it neither falls nor ends in a run error (nor fails in its set-up,
the weight shift before t = 0). The script prints, per
controller and setting, the largest value that walked, the smallest that did not, why
(the fall reason), and the true DCM error against the plan (RMS) of the largest that
walked; then every run it made. The bisection assumes walking is monotone in the
setting (each run it made is printed, so a non-monotone case shows). ``-`` under "not
at" means the top of the range walked.

    python scripts/sensing_limits.py [SCENARIO] [--controllers end_of_step tracking]
        [--settings latency noise_scale] [--max-latency 0.1] [--max-noise 100]
        [--noise-resolution 0.25] [--jobs N]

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
BASE = ROOT / "scenarios" / "walk_section4_tracking.toml"
CONTROLLERS = ("end_of_step", "tracking")
SETTINGS = ("latency", "noise_scale")


def walk(scenario, setting: str, value: float) -> tuple[bool, str, float | None]:
    """Run ``scenario`` with ``[sensing] setting = value``: (walked, why not, true DCM
    error RMS [m])."""
    from biped_dcm.errors import BipedDCMError
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.results import summarize

    sensing = dataclasses.replace(
        scenario.sensing, estimator="kinematic_inertial", **{setting: value}
    )
    sc = dataclasses.replace(scenario, sensing=sensing, pushes=())
    try:
        s = summarize(run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt)))
    except BipedDCMError as exc:  # the set-up (the weight shift before t = 0) failed
        return False, f"set-up failed: {exc}", None
    ok = not s["fell"] and not s["error"]
    why = "" if ok else (s["fall_reason"] or s["error"] or "")
    return ok, why, s["metrics"].get("dcm_error_rms")


def bisect(scenario, setting: str, grid: list[float]) -> dict:
    """The largest value of ``grid`` (ascending, ``grid[0]`` assumed to walk) that walks
    and the smallest above it that does not, by bisection; every run made."""
    trials = []

    def run(i: int) -> bool:
        ok, why, rms = walk(scenario, setting, grid[i])
        trials.append((grid[i], ok, why, rms))
        return ok

    lo, hi = 0, len(grid) - 1
    if run(hi):
        lo = hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if run(mid):
            lo = mid
        else:
            hi = mid
    by_value = {v: t for v, *t in trials}
    fail = grid[hi] if hi != lo else None
    return {
        "walks": grid[lo],
        "fails": fail,
        "why": by_value[fail][1] if fail is not None else "",
        "dcm_error_rms": by_value.get(grid[lo], (None, None, None))[2],
        "trials": sorted(trials),
    }


def job(path: str, controller: str, setting: str, grid: list[float]) -> tuple:
    from biped_dcm.scenario import load_scenario

    return (
        controller,
        setting,
        bisect(load_scenario(path).with_controller(controller), setting, grid),
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(BASE), help="a robot walk (no pushes)")
    ap.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS))
    ap.add_argument("--settings", nargs="+", choices=SETTINGS, default=list(SETTINGS))
    ap.add_argument("--max-latency", type=float, default=0.1, help="[s], at most 0.1")
    ap.add_argument("--max-noise", type=float, default=100.0, help="largest noise_scale")
    ap.add_argument("--noise-resolution", type=float, default=0.25)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    if not (0 < args.max_latency <= 0.1 and 0 < args.noise_resolution <= args.max_noise <= 100):
        ap.error("need 0 < --max-latency <= 0.1 and 0 < --noise-resolution <= --max-noise <= 100")

    from biped_dcm.scenario import load_scenario

    sc = load_scenario(args.scenario)
    dt = sc.sim.dt
    grids = {
        "latency": [i * dt for i in range(int(round(args.max_latency / dt)) + 1)],
        "noise_scale": [
            i * args.noise_resolution
            for i in range(int(round(args.max_noise / args.noise_resolution)) + 1)
        ],
    }
    t0 = time.perf_counter()
    calls = [(args.scenario, k, s, grids[s]) for k in args.controllers for s in args.settings]
    with ProcessPoolExecutor(max_workers=max(1, min(args.jobs, len(calls)))) as pool:
        results = {(k, s): row for k, s, row in pool.map(job, *zip(*calls, strict=True))}
    print(
        f"{sc.name}, kinematic-inertial estimator; one setting bisected at a time, the other "
        f"at its default (latency {sc.sensing.latency * 1000:g} ms, noise_scale "
        f"{sc.sensing.noise_scale:g}); walks = no fall, no run error\n"
        f"{'controller':<12} {'setting':<12} {'walks at':>9} {'not at':>7} "
        f"{'DCM err RMS':>11}  why not"
    )
    unit = {"latency": 1000.0, "noise_scale": 1.0}  # latency in ms
    for k in args.controllers:
        for s in args.settings:
            r = results[(k, s)]
            fails = f"{r['fails'] * unit[s]:>7.2f}" if r["fails"] is not None else "      -"
            rms = r["dcm_error_rms"]
            rms_text = f"{rms * 1000:>8.1f} mm" if rms is not None else " " * 11
            label = "latency [ms]" if s == "latency" else s
            print(
                f"{k:<12} {label:<12} {r['walks'] * unit[s]:>9.2f} {fails} {rms_text}  {r['why']}"
            )
    print("\nevery run: controller, setting, value, walked, DCM err RMS, why not")
    for (k, s), r in results.items():
        for value, ok, why, rms in r["trials"]:
            rms_text = f"{rms * 1000:.1f} mm" if rms is not None else "-"
            print(
                f"  {k:<12} {s:<12} {value * unit[s]:>7.2f} {'yes' if ok else 'no':<3} "
                f"{rms_text:>9} {why}"
            )
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
