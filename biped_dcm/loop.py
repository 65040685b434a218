"""The closed loop: one tick, whatever the backend.

    state = backend.observe()                       # COM, DCM, CoP at time t
    p     = controller.zmp(t, state.dcm, plan)      # eq. 15 / 17 / open loop
    p     = clamp(p, backend.support_polygon())     # if asked; saturation counted
    backend.advance(p, pushes.at(tick))             # one tick of physics
    recorder rows <- t, state, p, ...               # buffered, sent as columns

With ``[stepping] enabled``, a stage between the observation and the controller may
re-make the plan (step adjustment, :mod:`biped_dcm.stepping`); the controller, the
reference and the backend (``backend.replan``) use the new plan from that tick on.

The loop stops at the end of the plan plus ``sim.settle``, at a fall, or on
Ctrl-C; in every case the recording is closed and the results up to that point
are returned.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from biped_dcm.backends.base import Backend
from biped_dcm.controllers import make_controller
from biped_dcm.errors import BipedDCMError, FallDetected
from biped_dcm.planner import DcmPlan
from biped_dcm.pushes import PushSchedule
from biped_dcm.recording import COLORS
from biped_dcm.run_log import COLUMNS, N_COLUMNS, STAGES, RunLog, stage_times

__all__ = [
    "STAGES",
    "RunLog",
    "build_controller",
    "build_plan",
    "check_for_backend",
    "make_backend",
    "n_ticks_for",
    "run_scenario",
]
from biped_dcm.run_plots import RECORD_BLOCK, RunPlots
from biped_dcm.scenario import Scenario
from biped_dcm.support import ZmpClamp


def build_plan(scenario: Scenario) -> DcmPlan:
    """The DCM plan a scenario asks for."""
    p = scenario.plan
    return DcmPlan(
        np.asarray(p.footsteps, dtype=float),
        p.step_time,
        scenario.model.omega,
        dcm_end=None if p.dcm_end is None else np.asarray(p.dcm_end, dtype=float),
        initial_com=None if p.initial_com is None else np.asarray(p.initial_com, dtype=float),
        double_support=p.double_support,
    )


def build_stepping(scenario: Scenario, plan: DcmPlan):
    """The step-adjustment stage a scenario asks for, or None (``[stepping]`` off)."""
    if not scenario.stepping.enabled:
        return None
    from biped_dcm.stepping.stage import SteppingStage

    return SteppingStage(
        scenario.stepping,
        plan,
        scenario.sim.dt,
        (scenario.model.sole_length, scenario.model.sole_width),
        scenario.controller.zmp_margin,
        scenario.robot.stance_width,
        scenario.robot.swing_clearance,
    )


def build_controller(scenario: Scenario):
    """The ZMP controller a scenario asks for, with its resolved parameters."""
    c = scenario.controller
    if c.kind == "tracking":
        return make_controller("tracking", b=c.b)
    if c.kind == "end_of_step":
        return make_controller("end_of_step", min_horizon=c.min_horizon)
    return make_controller(c.kind)


def make_backend(scenario: Scenario, plan: DcmPlan):
    """The backend a scenario names (MuJoCo is imported only when asked for)."""
    if scenario.backend == "lip":
        from biped_dcm.backends.lip import LipBackend

        return LipBackend(scenario, plan)
    from biped_dcm.backends.mujoco import MujocoBackend

    return MujocoBackend(scenario, plan)


def check_for_backend(scenario: Scenario) -> None:
    """What only the backend can check about a scenario, before anything is run or written
    (on the robot: where the plan starts, the bodies pushes name). Raises ScenarioError."""
    if scenario.backend == "mujoco":
        _check_robot_start(scenario)
    if scenario.backend == "mujoco" and any(p.body is not None for p in scenario.pushes):
        from biped_dcm.backends.mujoco import push_bodies

        push_bodies(scenario)


#: How far inside the robot's initial support the plan's first DCM must be [m]: the
#: weight shift keeps its ZMP 0.01 m inside and needs room to stop the DCM there.
ROBOT_START_MARGIN = 0.02


def _check_robot_start(scenario: Scenario) -> None:
    """The plan's DCM at t = 0 must lie inside the robot's initial support (both soles,
    side by side on footprint 0): the weight shift brings it there with the CoP in that
    polygon, and a DCM outside the support cannot be held (it is a fall)."""
    from biped_dcm.errors import ScenarioError
    from biped_dcm.gait import gait_schedule
    from biped_dcm.scenario import ROBOT_SOLE
    from biped_dcm.support import SupportPolygon, convex_polygon, sole_corners

    plan = build_plan(scenario)
    feet = gait_schedule(plan, scenario.robot.stance_width).initial_feet
    corners = np.vstack([sole_corners(f, 0.0, *ROBOT_SOLE) for f in feet.values()])
    support = SupportPolygon(convex_polygon(corners))
    dcm0 = plan.sample(0.0).dcm
    if not support.contains(dcm0, ROBOT_START_MARGIN):
        p = scenario.plan
        key = "plan.dcm_end" if p.dcm_end is not None else "plan.step_time"
        raise ScenarioError(
            scenario.path,
            key,
            f"the plan's DCM at t = 0, ({dcm0[0]:.3f}, {dcm0[1]:.3f}) m, is not "
            f"{ROBOT_START_MARGIN:g} m inside the robot's initial support (both soles on "
            "footprint 0 and beside it), so the weight shift cannot bring it there; make "
            "step_time longer, the first step shorter or dcm_end nearer the last footprint "
            f"(got step_time = {p.step_time:g} s"
            + (f", dcm_end = [{p.dcm_end[0]:g}, {p.dcm_end[1]:g}]" if p.dcm_end else "")
            + ")",
        )


def run_scenario(
    scenario: Scenario,
    recorder,
    progress: Callable[[float, float], None] | None = None,
    *,
    backend: Backend | None = None,
    stop_when: Callable[[RunLog, Backend], str | None] | None = None,
) -> RunLog:
    """Run one scenario closed loop; always returns what was simulated.

    Args:
        scenario: the validated scenario.
        recorder: a :class:`~biped_dcm.recording.Recorder` or ``NullRecorder``
            sized for :func:`n_ticks_for` ticks.
        progress: called now and then with (sim time, total sim time) [s].
        backend: the world to run in, built for this scenario and its plan
            (:func:`build_plan`), not yet run; default :func:`make_backend`'s.
        stop_when: asked after every tick (it keeps its own pace) with the log so far
            and the backend; a text (why) ends the run there, as a run that reached its
            end (:attr:`RunLog.stopped_early`); ``None`` goes on.

    A solver failure mid-run (any :class:`~biped_dcm.errors.BipedDCMError`) ends the
    run. It is a fall when the backend finds a physical cause for it (a sole tipping,
    the COM outside the support, ...: :meth:`explain_fall`), the solver's message kept
    in the reason; otherwise it is an error of the run, not a fall:
    :attr:`RunLog.error`.

    Raises:
        KeyboardInterrupt: re-raised after the recording and log are closed;
            the partial log is attached as ``exc.run_log``.
    """
    plan = build_plan(scenario)
    controller = build_controller(scenario)
    if backend is None:
        backend = make_backend(scenario, plan)
    dt = scenario.sim.dt
    n = n_ticks_for(scenario)
    pushes = PushSchedule(scenario.pushes, dt)
    clamp = scenario.controller.clamp_zmp
    margin = scenario.controller.zmp_margin
    stepping = build_stepping(scenario, plan)

    rec = recorder
    table = np.full((n, N_COLUMNS), np.nan)
    table[:, COLUMNS["push_force"]] = 0.0
    plots = RunPlots(rec, table)
    backend.register_channels(rec)
    if stepping is not None:
        stepping.register_channels(rec)

    sole_len, sole_wid = scenario.model.sole_length, scenario.model.sole_width
    rec.log_static_footprints(np.asarray(scenario.plan.footsteps), sole_len, sole_wid)
    ts = np.arange(0.0, plan.t_end + 1e-9, 0.01)
    rec.log_static_path(
        "world/dcm/planned_path", np.array([plan.dcm(t) for t in ts]), COLORS["planned"]
    )
    rec.log_static_path(
        "world/com/planned_path", np.array([plan.sample(t).com for t in ts]), COLORS["com"]
    )
    ctrl_params = controller.params(plan.omega)
    rec.log_static_scenario(
        {**scenario.resolved(), "controller_resolved": ctrl_params}, scenario.source
    )

    log = RunLog(
        scenario=scenario,
        plan=plan,
        controller_params=ctrl_params,
        backend=backend.name,
        ticks=0,
        dt=dt,
        time=np.arange(n) * dt,
        saturated=np.zeros(n, dtype=bool),
        **{name: table[:, cols] for name, cols in COLUMNS.items() if name != "zmp_planned"},
    )
    step_prev = -1
    push_active = [False] * len(scenario.pushes)
    t_end, n_steps = plan.t_end, plan.n_steps
    reference = plan.reference
    saturated = log.saturated
    want_zmp = getattr(backend, "want_zmp", None)  # optional (backends.base.Backend)
    landed = getattr(backend, "landed_position", None)  # optional, as want_zmp
    backend_record = backend.record
    clamp_fast = ZmpClamp(margin)
    # Stage clocks [s]: measure, controller, advance, recording, whole ticks.
    clock = time.perf_counter
    t_measure = t_control = t_advance = t_record = 0.0
    wall0 = clock()
    next_progress = wall0 + 1.0
    tick = 0
    try:
        for tick in range(n):
            t = tick * dt
            c0 = clock()
            m = backend.observe()
            c1 = clock()
            if stepping is not None:
                adapted = stepping.update(tick, t, m.dcm, m.com, landed)
                if adapted is not None:
                    plan = log.plan = adapted
                    reference, t_end = plan.reference, plan.t_end
                    backend.replan(plan)
                    rec.event(t, stepping.describe_last(), "WARN")
                stepping.record(tick)
            ref = reference(t)
            wanted = controller.zmp(t, m.dcm, plan)
            if clamp:
                zmp, sat = clamp_fast(backend.support_polygon(), wanted)
            else:
                zmp, sat = wanted, False
            if want_zmp is not None:
                want_zmp(wanted)
            push = pushes.at(tick)
            force = push.force
            c2 = clock()

            true = backend.truth()
            np.concatenate(  # the row in COLUMNS order: planned, measured, commands, truth
                (ref, m.dcm, m.com, m.cop, wanted, zmp, force, true.dcm, true.com),
                out=table[tick],
            )
            saturated[tick] = sat
            log.ticks = tick + 1
            if tick % 10 == 0:
                plots.support(tick, backend.support_polygon())
            backend_record(rec, tick)

            k = plan.step_index(t) if t < t_end else n_steps
            if k != step_prev:
                text = (
                    f"step {k} starts: support on footprint {k}"
                    if k < n_steps
                    else "last step ended: standing"
                )
                rec.event(t, text)
                step_prev = k
            for i, p in enumerate(scenario.pushes):
                first, stop = pushes.window(i)
                active = first <= tick < stop
                if active != push_active[i]:
                    rec.event(
                        t,
                        f"push {i} {'starts' if active else 'ends'}: "
                        f"force ({p.force[0]:g}, {p.force[1]:g}) N",
                        "WARN",
                    )
                    push_active[i] = active
            c3 = clock()

            backend.advance(zmp, push)
            c4 = clock()
            reason = backend.fall_reason()
            if reason is not None:
                raise FallDetected(t + dt, reason)
            if (tick + 1) % RECORD_BLOCK == 0:
                rec.maybe_flush(tick + 1)
            if stop_when is not None:
                why = stop_when(log, backend)
                if why is not None:
                    log.stopped_early = why
                    rec.event(t + dt, f"run stopped early: {why}")
                    break
            t_measure += c1 - c0
            t_control += c2 - c1
            t_record += c3 - c2 + clock() - c4
            t_advance += c4 - c3
            if progress is not None and c4 > next_progress:
                progress(t, n * dt)
                next_progress = clock() + 1.0
    except FallDetected as fall:
        log.fell, log.fall_time = True, fall.time
        log.fall_cause, log.fall_reason = _explain_fall(backend, fall.reason, criterion=True)
        rec.event(fall.time, f"FALL: {log.fall_reason}", "ERROR")
    except KeyboardInterrupt as exc:
        log.interrupted = True
        _finish(log, rec, backend, plots, wall0, (t_measure, t_control, t_advance, t_record))
        _stepping_results(log, stepping)
        exc.run_log = log
        raise
    except BipedDCMError as exc:
        # A solver failure: a fall if the robot is physically going down, else an error.
        t_fail = log.ticks * dt
        log.error = str(exc)
        cause, reason = _explain_fall(backend, f"solver failure: {exc}", criterion=False)
        if cause != "solver":
            log.fell, log.fall_time = True, t_fail
            log.fall_cause, log.fall_reason = cause, reason
            rec.event(t_fail, f"FALL: {log.fall_reason}", "ERROR")
        else:
            rec.event(t_fail, f"run failed: {reason}", "ERROR")
    _finish(log, rec, backend, plots, wall0, (t_measure, t_control, t_advance, t_record))
    _stepping_results(log, stepping)
    return log


def _stepping_results(log: RunLog, stepping) -> None:
    """The step adjustment's metrics and nominal plan in the log (when it ran)."""
    if stepping is None:
        return
    log.plan_nominal = stepping.nominal
    log.extra.update(stepping.metrics())
    log.extra["stepping_time_per_tick_us"] = 1e6 * stepping.solve_time / max(log.ticks, 1)


def _explain_fall(backend, detail: str, criterion: bool) -> tuple[str, str]:
    """``(fall_cause, fall_reason)``: the backend's physical explanation of a fall, with
    ``detail`` (the backend's fall criterion that fired, or the solver's message) kept in
    the reason."""
    explain = getattr(backend, "explain_fall", None)
    if explain is None:
        return ("fall" if criterion else "solver"), detail
    return explain(detail, criterion)


def _finish(log: RunLog, rec, backend, plots: RunPlots, wall0: float, clocks: tuple) -> None:
    log.wall_time = time.perf_counter() - wall0
    try:
        log.extra.update(getattr(backend, "run_metrics", lambda: {})())
        log.series.update(getattr(backend, "run_series", lambda: {})())
        stage_times(log, clocks)
    finally:
        backend.close()
        plots.copy(log.ticks)
        rec.close(log.ticks)


def unstarted_log(scenario: Scenario, interrupted: bool = False) -> RunLog:
    """The log of a run that stopped before its first tick (during the set-up)."""
    plan = build_plan(scenario)
    n = n_ticks_for(scenario)
    table = np.full((n, N_COLUMNS), np.nan)
    return RunLog(
        scenario=scenario,
        plan=plan,
        controller_params=build_controller(scenario).params(plan.omega),
        backend=scenario.backend,
        ticks=0,
        dt=scenario.sim.dt,
        time=np.arange(n) * scenario.sim.dt,
        saturated=np.zeros(n, dtype=bool),
        interrupted=interrupted,
        **{name: table[:, cols] for name, cols in COLUMNS.items() if name != "zmp_planned"},
    )


def n_ticks_for(scenario: Scenario) -> int:
    """Ticks a scenario runs at most (plan plus settle)."""
    p = scenario.plan
    t_end = len(p.footsteps) * p.step_time + scenario.sim.settle
    return int(round(t_end / scenario.sim.dt)) + 1
