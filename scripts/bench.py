"""Benchmark the full closed loop against bare MuJoCo stepping of the same model.

Runs one walking scenario (default ``scenarios/walk_section4_tracking.toml``: 1 kHz, IK
every tick, the DCM tracking controller, ZMP realisation by the whole-body QP, recording
on, into a temporary ``.rrd``, as ``biped-dcm run`` records: Rerun in a writer process of
its own) several times, and, in the same process and run, bare
``mj_step`` of the same MuJoCo scene (:data:`BARE_FACTOR` times as many ticks, timed per
tick): the robot standing on the MJCF's own position servos at its ``stand`` keyframe
(its feet in contact, as in the walk). Prints, for each, the median wall time over the
repetitions, the real-time factor and the ratio loop / bare, and the share of a loop
tick spent in each stage (the medians of the loop's own stage clocks,
:data:`biped_dcm.loop.STAGES`), and how the whole-body QP's solves of the last run were
solved (on last tick's active set, by the active-set iteration, by the fallback solver).
Figures only; it checks nothing and writes nothing that outlives it.

Beside it, for scale, one bare ``mj_step`` from each of the walk's own states (MuJoCo's
state after every tick of one more run, replayed with ``mj_setState``, its own time
subtracted): what the physics of the motion the loop steps costs.

Then, of one more run of the walk, how much of a tick is spent inside calls to compiled
code (the numba kernels, Pinocchio, MuJoCo's C functions; each call timed by a wrapper
whose own cost is subtracted) and how much in the Python around them: what a tick
written in Python costs beyond its compiled work (:func:`compiled_time`).

Timed: the tick loop of :func:`biped_dcm.loop.run_scenario` (``RunLog.wall_time``), not
the set-up before it (model loading, the initial weight shift) nor the recording's final
flush after it; both are printed separately.

The time outside the tick loop is measured in fresh processes (warm kernel cache, cold
imports), as a ``biped-dcm run`` pays it: once as one run (the imports, then
``run_scenario`` less its tick loop), and once broken down, phase by phase, in the order a
run meets them: the imports of a run, the models (Pinocchio's and MuJoCo's), the compiled
kernels (loaded from their cache), the backend's set-up (its own MuJoCo model, the IK and
the QP) with the initial weight shift, and the rest of ``run_scenario`` outside its tick
loop (mostly the recording's final flush: the run's time outside the loop less one more
backend set-up). The breakdown's sum exceeds the single run's by the MuJoCo model the
backend loads again.

Last, the step adjustment's cost (``[stepping]``), on both backends: the point-mass
scenario ``scenarios/lip_stepping_push_forward_tracking.toml`` (an 18 N s push the feet
step out of) and the robot's ``scenarios/push_stepping_forward_tracking.toml`` (18 N s),
each run as many times without recording, and the median of the adapter's and the
re-plans' wall time averaged over all its ticks, and per solve.

The machine may be shared: quote the medians and ratios of one run of this script.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_T_START = time.perf_counter()  # the start-up child's imports are timed from here

DEFAULT_SCENARIO = Path(__file__).resolve().parents[1] / "scenarios/walk_section4_tracking.toml"
STEPPING_SCENARIOS = tuple(
    Path(__file__).resolve().parents[1] / "scenarios" / f"{name}.toml"
    for name in ("lip_stepping_push_forward_tracking", "push_stepping_forward_tracking")
)
#: Bare stepping runs this many times the loop's ticks per repetition (~0.6 s on the
#: robot, about the loop's own wall time), so that both sample the shared machine over a
#: similar stretch: 6000 bare steps take ~60 ms, and their time varied by 25 % between runs.
BARE_FACTOR = 10
STAGE_LABELS = {
    "measure": "measure (support phase, judging)",
    "estimate": "state estimator (sensors -> DCM)",
    "controller": "controller (stepping, plan, eq. 17, clamp)",
    "wbc": "ZMP realisation (WBC QP)",
    "ik": "IK (eq. 39)",
    "mujoco": "MuJoCo step (+ contacts, push)",
    "recording": "recording (rows, events, flushes)",
    "other": "other (loop, fall check, timers)",
}


STARTUP_PHASES = {
    "imports": "imports (loop, backend, recording)",
    "models": "models (Pinocchio, MuJoCo)",
    "kernels": "compiled kernels (from the cache)",
    "backend": "backend set-up and weight shift",
    "rest": "the rest (final flush), by difference",
}


def _recorder(scenario, record: bool, rrd: Path):
    from biped_dcm.loop import n_ticks_for
    from biped_dcm.recording import NullRecorder, Recorder
    from biped_dcm.recording.writer_process import take

    n = n_ticks_for(scenario)
    if not record:
        return NullRecorder(n, scenario.sim.dt)
    # As `biped-dcm run` records: Rerun in the writer process prestart() started.
    recorder = Recorder(rrd, n, scenario.sim.dt, writer=take())
    recorder.use_standard_layout(extra_3d=scenario.backend == "mujoco")
    return recorder


def startup_child(path: str, record: bool, phases: bool, rrd: Path) -> dict:
    """In a fresh process: the wall time [s] outside the tick loop of one run of ``path``,
    as ``{"outside": wall}``, or (``phases``) by phase (:data:`STARTUP_PHASES`), each
    ``(wall, cpu)`` [s], ``cpu`` this process's CPU time (less disturbed by other
    processes on a shared machine; ``None`` for the last phase, whose CPU time the tick
    loop's would swamp: it is not measured)."""
    from biped_dcm.cli import headless

    headless()  # as `biped-dcm run` starts
    from biped_dcm.scenario import load_scenario

    robot = load_scenario(path).backend == "mujoco"
    if record:
        from biped_dcm.recording.writer_process import prestart

        prestart()  # as `biped-dcm run` does, before the run's imports
    import biped_dcm.loop as loop

    if robot:
        import biped_dcm.backends.mujoco  # noqa: F401
    if record:
        import biped_dcm.recording.recorder  # noqa: F401
    clocks = [(time.perf_counter() - _T_START, time.process_time())]  # since start-up

    def lap() -> tuple[float, float]:
        clocks.append((time.perf_counter(), time.process_time()))
        (w0, c0), (w1, c1) = clocks[-2], clocks[-1]
        return (w1 - w0, c1 - c0)

    times = {"imports": clocks[0]}
    clocks.append((time.perf_counter(), time.process_time()))
    scenario = load_scenario(path)
    if not phases:
        log = loop.run_scenario(scenario, _recorder(scenario, record, rrd))
        return {"outside": clocks[0][0] + lap()[0] - log.wall_time}
    if robot:
        from biped_dcm.backends.mujoco_kernels import load_kernels
        from biped_dcm.robot.model import load_mujoco, robot_model

        robot_model()
        load_mujoco(scene=True)
        times["models"] = lap()
        load_kernels(fallback=False)  # what a run loads
        times["kernels"] = lap()
    else:
        times["models"] = times["kernels"] = (0.0, 0.0)
    loop.make_backend(scenario, loop.build_plan(scenario))
    times["backend"] = backend = lap()
    # The run builds a backend of its own: the rest of its time outside the tick loop.
    log = loop.run_scenario(scenario, _recorder(scenario, record, rrd))
    times["rest"] = (max(lap()[0] - log.wall_time - backend[0], 0.0), None)
    return times


def startup(path: str, record: bool, folder: str, phases: bool) -> dict:
    """:func:`startup_child` in a fresh Python process."""
    cmd = [sys.executable, __file__, path, "--startup-child", "phases" if phases else "run"]
    cmd += ["--rrd", str(Path(folder) / "startup.rrd")] + ([] if record else ["--no-record"])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def uncompiled_modules() -> int:
    """How many of the package's modules have no bytecode matching their source: a fresh
    process compiles those from source (~2 ms each), and writes the bytecode for the next
    one unless the interpreter is told not to (``PYTHONDONTWRITEBYTECODE``, some shared
    machines set it)."""
    import importlib.util

    root = Path(__file__).resolve().parents[1] / "biped_dcm"
    missing = 0
    for source in root.rglob("*.py"):
        cached = Path(importlib.util.cache_from_source(str(source)))
        if not cached.exists() or cached.stat().st_mtime < source.stat().st_mtime:
            missing += 1
    return missing


def whole_run(path: str, record: bool, folder: str) -> tuple[float, float]:
    """``(process wall, tick loop wall)`` [s] of one ``biped-dcm run`` of ``path`` as a
    user starts it: a fresh interpreter, the console script's entry, its exit included
    (timed from here, the tick loop from the results JSON)."""
    out = Path(folder) / "whole"
    cmd = [sys.executable, "-m", "biped_dcm.cli", "run", path, "--out", str(out), "--quiet"]
    cmd += [] if record else ["--no-rrd"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    from biped_dcm.scenario import load_scenario

    name = load_scenario(path).name
    result = json.loads((out / f"{name}.json").read_text())
    return wall, float(result["wall_time"])


def bare_mujoco(n_steps: int, dt: float) -> float:
    """Wall time [s] of ``n_steps`` bare ``mj_step`` calls of the scene, standing."""
    import mujoco

    from biped_dcm.robot.model import load_mujoco

    model, data = load_mujoco(scene=True)
    model.opt.timestep = dt
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_forward(model, data)
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n_steps):
        step(model, data)
    wall = time.perf_counter() - t0
    if data.ncon == 0:
        raise RuntimeError("the bare model lost its foot contacts: not comparable")
    return wall


def replayed_mujoco(scenario, repetitions: int) -> float | None:
    """Median wall time [s] of one bare ``mj_step`` from each of the walk's own states
    (MuJoCo's integration state after every tick of one run, replayed with
    ``mj_setState``, whose own time is subtracted): the physics of the motion the loop
    steps; None on the point mass."""
    if scenario.backend != "mujoco":
        return None
    import mujoco
    import numpy as np

    from biped_dcm.loop import build_plan, make_backend, n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder

    kind = mujoco.mjtState.mjSTATE_INTEGRATION
    backend = make_backend(scenario, build_plan(scenario))
    model, data = backend.sim.model, backend.sim.data
    states = []

    def keep(log, _backend):
        state = np.empty(mujoco.mj_stateSize(model, kind))
        mujoco.mj_getState(model, data, state, kind)
        states.append(state)

    run_scenario(scenario, NullRecorder(n_ticks_for(scenario), scenario.sim.dt),
                 backend=backend, stop_when=keep)  # fmt: skip
    replay = mujoco.MjData(model)
    walls = []
    passes = range(BARE_FACTOR)  # as for bare stepping: a stretch like the loop's
    for _ in range(repetitions):
        t0 = time.perf_counter()
        for _ in passes:
            for state in states:
                mujoco.mj_setState(model, replay, state, kind)
        t1 = time.perf_counter()
        for _ in passes:
            for state in states:
                mujoco.mj_setState(model, replay, state, kind)
                mujoco.mj_step(model, replay)
        t2 = time.perf_counter()
        walls.append(((t2 - t1) - (t1 - t0)) / (BARE_FACTOR * len(states)))
    return statistics.median(walls)


def run_loop(scenario, record: bool, folder: str, rep: int) -> tuple:
    """One closed-loop run: (RunLog, set-up + close time [s] outside the tick loop, the
    whole-body QP's solves by how they were solved (:func:`qp_counts`))."""
    from biped_dcm.loop import build_plan, make_backend, run_scenario

    rrd = Path(folder) / f"bench-{rep}.rrd"
    recorder = _recorder(scenario, record, rrd)
    t0 = time.perf_counter()
    backend = make_backend(scenario, build_plan(scenario))
    log = run_scenario(scenario, recorder, backend=backend)
    total = time.perf_counter() - t0
    if record:
        rrd.unlink(missing_ok=True)
    if log.fell or log.interrupted:
        raise RuntimeError(f"the benchmark walk did not complete: {log.fall_reason}")
    return log, total - log.wall_time, qp_counts(backend)


#: The Pinocchio functions the robot's tick calls (module attributes: every caller looks
#: them up on the module when it calls, so a wrapper put there sees every call).
PINOCCHIO_CALLS = (
    "computeAllTerms", "updateFramePlacements", "updateFramePlacement", "difference",
    "log3", "computeJointJacobians", "jacobianCenterOfMass", "centerOfMass",
    "framesForwardKinematics", "getFrameJacobian", "integrate", "forwardKinematics",
)  # fmt: skip


def compiled_time(scenario, record: bool, folder: str) -> tuple[float, float] | None:
    """``(compiled, calls)``: of one more run of the robot's walk, the wall time a tick
    spends inside calls to compiled code [us] (numba kernels, Pinocchio, MuJoCo's C
    functions, each call's dispatch and argument conversion included) and the compiled
    calls a tick. The loop's tick less the compiled time is the Python around them: what
    a tick out of Python could remove, the compiled time what it could not. Each call is
    timed by a wrapper (two clock reads), whose own cost, measured on a call of nothing,
    is subtracted; the wrappers go in after the backend's set-up (every kernel is loaded
    by then) and come out after the run. None on the point mass."""
    if scenario.backend != "mujoco":
        return None
    import mujoco
    import numba.core.registry
    import pinocchio

    from biped_dcm.loop import build_plan, make_backend, run_scenario

    clock = time.perf_counter
    spent = [0.0, 0]

    def timed(f):
        def call(*args, **kwargs):
            t0 = clock()
            try:
                return f(*args, **kwargs)
            finally:
                spent[0] += clock() - t0
                spent[1] += 1

        return call

    noop = timed(lambda: None)
    t0 = clock()
    for _ in range(20000):
        noop()
    # the wrapper's own cost inside its clock reads, taken as the loop's per-call time
    # less a bare call of nothing (so a little under what the wrapper adds)
    t1 = clock()
    bare = lambda: None  # noqa: E731
    for _ in range(20000):
        bare()
    overhead = ((t1 - t0) - (clock() - t1)) / 20000

    recorder = _recorder(scenario, record, Path(folder) / "compiled.rrd")
    backend = make_backend(scenario, build_plan(scenario))
    patched = []  # (owner, name, original)
    for name in PINOCCHIO_CALLS:
        patched.append((pinocchio, name, getattr(pinocchio, name)))
    for name in dir(mujoco):
        if name.startswith(("mj_", "mju_")) and callable(getattr(mujoco, name)):
            patched.append((mujoco, name, getattr(mujoco, name)))
    dispatcher = numba.core.registry.CPUDispatcher
    for mod_name, module in list(sys.modules.items()):
        if mod_name.startswith("biped_dcm") and module is not None:
            for name, value in list(vars(module).items()):
                if isinstance(value, dispatcher):
                    patched.append((module, name, value))
    for owner, name, f in patched:
        setattr(owner, name, timed(f))
    try:
        spent[:] = [0.0, 0]
        log = run_scenario(scenario, recorder, backend=backend)
    finally:
        for owner, name, f in patched:
            setattr(owner, name, f)
    ticks = max(log.ticks, 1)
    compiled = (spent[0] - spent[1] * overhead) / ticks
    return 1e6 * compiled, spent[1] / ticks


def qp_counts(backend) -> dict | None:
    """The whole-body QP's solves of a run (the weight shift's included): on last tick's
    active set, by the active-set iteration's steps, by the fallback solver; None
    without a QP (the point mass)."""
    wbc = getattr(backend, "wbc", None)
    if wbc is None:
        return None
    return {"guess": wbc.guessed, "iteration": wbc.iterated, "fallback": wbc.misses}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO))
    parser.add_argument("--repetitions", type=int, default=5, help="runs of each (median)")
    parser.add_argument("--no-record", action="store_true", help="NullRecorder instead")
    parser.add_argument("--startup-child", choices=("run", "phases"), help=argparse.SUPPRESS)
    parser.add_argument("--rrd", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.startup_child:
        times = startup_child(
            args.scenario, not args.no_record, args.startup_child == "phases", args.rrd
        )
        print(json.dumps(times))
        return 0
    if args.repetitions < 1:
        parser.error("--repetitions must be >= 1")

    from biped_dcm.loop import STAGES
    from biped_dcm.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    dt = scenario.sim.dt
    record = not args.no_record
    if record:
        from biped_dcm.recording.writer_process import prestart

        prestart()
    loop_walls, bare_walls, outside, stages = [], [], [], {k: [] for k in STAGES}
    ticks = None
    with tempfile.TemporaryDirectory() as folder:
        for rep in range(args.repetitions):
            # Interleaved, so that both see the same share of a shared machine.
            log, rest, counts = run_loop(scenario, record, folder, rep)
            ticks = log.ticks
            loop_walls.append(log.wall_time)
            outside.append(rest)
            for k in STAGES:
                stages[k].append(log.time_per_tick_us[k])
            bare_walls.append(bare_mujoco(BARE_FACTOR * ticks, dt) / BARE_FACTOR)
        replayed = replayed_mujoco(scenario, args.repetitions)
        compiled = compiled_time(scenario, record, folder)
        uncompiled = uncompiled_modules()
        cold = [startup(args.scenario, record, folder, phases=False) for _ in range(3)]
        broken = [startup(args.scenario, record, folder, phases=True) for _ in range(3)]
        whole = [whole_run(args.scenario, record, folder) for _ in range(3)]

    sim_time = ticks * dt
    loop_wall = statistics.median(loop_walls)
    bare_wall = statistics.median(bare_walls)
    loop_tick = 1e6 * loop_wall / ticks
    bare_tick = 1e6 * bare_wall / ticks
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"scenario      {scenario.name} ({scenario.backend}, {scenario.controller.kind})")
    print(
        f"ticks         {ticks} x {1e3 * dt:g} ms = {sim_time:.3f} s simulated; "
        f"{args.repetitions} repetitions, medians; recording {'on' if record else 'off'}"
    )
    print(f"machine       {os.cpu_count()} cores, load average {load:.2f} at the end")
    print()
    print(f"{'':14s}{'wall [s]':>10s}{'per tick [us]':>15s}{'real time x':>13s}")
    print(f"{'full loop':14s}{loop_wall:10.3f}{loop_tick:15.1f}{sim_time / loop_wall:13.1f}")
    print(f"{'bare mj_step':14s}{bare_wall:10.3f}{bare_tick:15.1f}{sim_time / bare_wall:13.1f}")
    print(f"ratio loop / bare tick: {loop_tick / bare_tick:.1f}")
    print(
        "(bare mj_step: the same scene standing on its keyframe, its position servos "
        "holding it, so that it keeps its foot contacts; the loop steps it walking, on "
        "torque motors)"
    )
    if replayed is not None:
        print(
            f"for scale, mj_step replayed from the walk's own states: {1e6 * replayed:.1f} us "
            "a step (noisier than the bare figure: a difference of two timings)"
        )
    if compiled is not None:
        inside, calls = compiled
        print(
            f"inside compiled code (numba kernels, Pinocchio, MuJoCo; {calls:.0f} calls a "
            f"tick, timed call by call in one more run): {inside:.1f} us a tick, "
            f"{inside / bare_tick:.1f}x bare mj_step; the rest of the loop's tick, "
            f"{loop_tick - inside:.1f} us, is the Python around them"
        )
    print(
        f"outside the tick loop, in this process (set-up, weight shift, final flush; "
        f"imports and kernels already loaded): {statistics.median(outside):.2f} s"
    )
    print()
    print(
        "outside the tick loop, a fresh process (imports included, kernels from their cache; "
        "medians of 3):"
    )
    print(f"  {'':38s}{'wall [s]':>9s}{'CPU [s]':>9s}")
    print(f"  {'one run':38s}{statistics.median(c['outside'] for c in cold):9.2f}")
    for k, label in STARTUP_PHASES.items():
        cpus = [b[k][1] for b in broken if b[k][1] is not None]
        cpu = f"{statistics.median(cpus):9.2f}" if cpus else f"{'-':>9s}"
        print(f"  {label:38s}{statistics.median(b[k][0] for b in broken):9.2f}{cpu}")
    total = statistics.median(sum(b[k][0] for k in STARTUP_PHASES) for b in broken)
    print(f"  {'sum of the phases':38s}{total:9.2f}")
    w = statistics.median(p for p, _ in whole)
    out_w = statistics.median(p - t for p, t in whole)
    print(
        f"  a whole `biped-dcm run` process: {w:.2f} s, of which {out_w:.2f} s outside its tick "
        "loop (the interpreter's start and exit included)"
    )
    if uncompiled:
        print(
            f"  ({uncompiled} of the package's modules without bytecode: each fresh process "
            "compiled them from source"
            + (
                ", this interpreter writing none (PYTHONDONTWRITEBYTECODE)"
                if sys.flags.dont_write_bytecode
                else ""
            )
            + "; `python -m compileall biped_dcm` writes it, as a first import does elsewhere)"
        )
    print()
    med = {k: statistics.median(v) for k, v in stages.items()}
    total = sum(med.values())
    print(f"{'stage':38s}{'us/tick':>9s}{'share':>8s}")
    for k in sorted(STAGES, key=lambda s: -med[s]):
        print(f"{STAGE_LABELS[k]:38s}{med[k]:9.1f}{100 * med[k] / total:7.1f}%")
    print(f"{'sum':38s}{total:9.1f}")
    if counts is not None:
        solves = sum(counts.values())
        shares = ", ".join(f"{k} {100 * v / solves:.1f}% ({v})" for k, v in counts.items())
        print(f"whole-body QP solves (last run, {solves}), solved by: {shares}")
    print()
    stepping_cost(args.repetitions)
    return 0


def stepping_cost(repetitions: int) -> None:
    """Print the step adjustment's cost on :data:`STEPPING_SCENARIOS` (medians)."""
    for path in STEPPING_SCENARIOS:
        _stepping_cost(path, repetitions)


def _stepping_cost(path: Path, repetitions: int) -> None:
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.scenario import load_scenario

    scenario = load_scenario(path)
    per_tick, per_solve, solves = [], [], 0
    for _ in range(repetitions):
        log = run_scenario(scenario, NullRecorder(n_ticks_for(scenario), scenario.sim.dt))
        solves = log.extra["stepping_solves"]
        per_tick.append(log.extra["stepping_time_per_tick_us"])
        per_solve.append(per_tick[-1] * log.ticks / max(solves, 1))
    print(
        f"step adjustment ({scenario.name}, {scenario.backend}, {log.ticks} ticks, "
        f"{solves} solves): "
        f"{statistics.median(per_tick):.2f} us/tick on average over the run, "
        f"{statistics.median(per_solve):.0f} us per solve "
        "(its re-plan and the ankle checks included)"
    )


if __name__ == "__main__":
    sys.exit(main())
