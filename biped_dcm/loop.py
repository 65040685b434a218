"""The closed loop: one tick, whatever the backend.

    state = backend.measure()                       # COM, DCM, CoP at time t
    p     = controller.zmp(t, state.dcm, plan)      # eq. 15 / 17 / open loop
    p     = clamp(p, backend.support_polygon())     # if asked; saturation counted
    backend.advance(p, pushes(t))                   # one tick of physics
    recorder rows <- t, state, p, ...               # buffered, sent as columns

The loop stops at the end of the plan plus ``sim.settle``, at a fall, or on
Ctrl-C; in every case the recording is closed and the results up to that point
are returned.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from biped_dcm.controllers import make_controller
from biped_dcm.errors import BipedDCMError, FallDetected
from biped_dcm.planner import DcmPlan
from biped_dcm.recording import COLORS
from biped_dcm.scenario import PushSpec, Scenario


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


class PushSchedule:
    """Sum of the scenario's pushes active at a time (windows are [start, end))."""

    def __init__(self, pushes: tuple[PushSpec, ...]) -> None:
        self.pushes = pushes
        self._force = np.zeros(2)

    def force(self, t: float) -> np.ndarray:
        f = self._force
        f[:] = 0.0
        for p in self.pushes:
            if p.start <= t < p.end:
                f[0] += p.force[0]
                f[1] += p.force[1]
        return f


@dataclass
class RunLog:
    """What a run produced, tick by tick (rows ``[0, ticks)`` are valid)."""

    scenario: Scenario
    plan: DcmPlan
    controller_params: dict
    backend: str
    ticks: int
    dt: float
    time: np.ndarray
    dcm_planned: np.ndarray
    dcm_measured: np.ndarray
    com_measured: np.ndarray
    com_planned: np.ndarray
    zmp_command: np.ndarray
    zmp_wanted: np.ndarray
    cop: np.ndarray
    push_force: np.ndarray
    saturated: np.ndarray
    fell: bool = False
    fall_time: float | None = None
    fall_reason: str | None = None
    interrupted: bool = False
    error: str | None = None
    wall_time: float = 0.0
    extra: dict = field(default_factory=dict)


def run_scenario(
    scenario: Scenario,
    recorder,
    progress: Callable[[float, float], None] | None = None,
) -> RunLog:
    """Run one scenario closed loop; always returns what was simulated.

    Args:
        scenario: the validated scenario.
        recorder: a :class:`~biped_dcm.recording.Recorder` or ``NullRecorder``
            sized for :func:`n_ticks_for` ticks.
        progress: called now and then with (sim time, total sim time) [s].

    Raises:
        KeyboardInterrupt: re-raised after the recording and log are closed;
            the partial log is attached as ``exc.run_log``.
    """
    plan = build_plan(scenario)
    controller = build_controller(scenario)
    backend = make_backend(scenario, plan)
    dt = scenario.sim.dt
    n = n_ticks_for(scenario)
    pushes = PushSchedule(scenario.pushes)
    clamp = scenario.controller.clamp_zmp
    margin = scenario.controller.zmp_margin

    rec = recorder
    dcm_x = rec.channel("plots/dcm_x", 2, names=["planned", "measured"])
    dcm_y = rec.channel("plots/dcm_y", 2, names=["planned", "measured"])
    zmp_plot = rec.channel(
        "plots/zmp",
        6,
        names=["command x", "command y", "CoP x", "CoP y", "planned x", "planned y"],
    )
    push_plot = rec.channel("plots/push", 2, names=["fx", "fy"])
    dcm_err_plot = rec.channel("plots/dcm_error", 1, names=["|DCM error|"])
    p_dcm_planned = rec.channel(
        "world/dcm/planned", 3, "points3d", every=10, radius=0.012, color=COLORS["planned"]
    )
    p_dcm_meas = rec.channel(
        "world/dcm/measured", 3, "points3d", every=10, radius=0.012, color=COLORS["measured"]
    )
    p_com = rec.channel("world/com", 3, "points3d", every=10, radius=0.015, color=COLORS["com"])
    p_zmp = rec.channel(
        "world/zmp/command", 3, "points3d", every=10, radius=0.012, color=COLORS["zmp"]
    )
    p_cop = rec.channel("world/cop", 3, "points3d", every=10, radius=0.01, color=COLORS["cop"])
    p_push = rec.channel("world/push", 6, "arrows3d", every=10)
    p_support = rec.channel("world/support", 24, "strip3d", every=10)
    backend.register_channels(rec)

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
        dcm_planned=np.full((n, 2), np.nan),
        dcm_measured=np.full((n, 2), np.nan),
        com_measured=np.full((n, 3), np.nan),
        com_planned=np.full((n, 2), np.nan),
        zmp_command=np.full((n, 2), np.nan),
        zmp_wanted=np.full((n, 2), np.nan),
        cop=np.full((n, 2), np.nan),
        push_force=np.zeros((n, 2)),
        saturated=np.zeros(n, dtype=bool),
    )
    step_prev = -1
    push_active = [False] * len(scenario.pushes)
    wall0 = time.perf_counter()
    next_progress = wall0 + 1.0
    tick = 0
    try:
        for tick in range(n):
            t = tick * dt
            m = backend.measure()
            sample = plan.sample(t)
            wanted = controller.zmp(t, m.dcm, plan)
            if clamp:
                res = backend.support_polygon().clamp(wanted, margin)
                zmp, sat = res.zmp, res.saturated
            else:
                zmp, sat = wanted, False
            force = pushes.force(t)

            log.dcm_planned[tick] = sample.dcm
            log.dcm_measured[tick] = m.dcm
            log.com_measured[tick] = m.com
            log.com_planned[tick] = sample.com
            log.zmp_command[tick] = zmp
            log.zmp_wanted[tick] = wanted
            log.cop[tick] = m.cop
            log.push_force[tick] = force
            log.saturated[tick] = sat
            log.ticks = tick + 1

            dcm_x[tick] = (sample.dcm[0], m.dcm[0])
            dcm_y[tick] = (sample.dcm[1], m.dcm[1])
            zmp_plot[tick] = (zmp[0], zmp[1], m.cop[0], m.cop[1], sample.zmp[0], sample.zmp[1])
            push_plot[tick] = force
            dcm_err_plot[tick, 0] = np.hypot(*(m.dcm - sample.dcm))
            if tick % 10 == 0:
                p_dcm_planned[tick] = (sample.dcm[0], sample.dcm[1], 0.004)
                p_dcm_meas[tick] = (m.dcm[0], m.dcm[1], 0.004)
                p_com[tick] = m.com
                p_zmp[tick] = (zmp[0], zmp[1], 0.003)
                p_cop[tick] = (m.cop[0], m.cop[1], 0.003)
                scale = 0.01  # 1 cm per N
                p_push[tick] = (
                    m.com[0],
                    m.com[1],
                    m.com[2],
                    force[0] * scale,
                    force[1] * scale,
                    0.0,
                )
                poly = backend.support_polygon().vertices
                p_support[tick, : 3 * len(poly)] = np.column_stack(
                    [poly, np.full(len(poly), 0.002)]
                ).ravel()[:24]
            backend.record(rec, tick)

            k = sample.step_index if t < plan.t_end else plan.n_steps
            if k != step_prev:
                text = (
                    f"step {k} starts: support on footprint {k}"
                    if k < plan.n_steps
                    else "last step ended: standing"
                )
                rec.event(t, text)
                step_prev = k
            for i, p in enumerate(scenario.pushes):
                active = p.start <= t < p.end
                if active != push_active[i]:
                    rec.event(
                        t,
                        f"push {i} {'starts' if active else 'ends'}: "
                        f"force ({p.force[0]:g}, {p.force[1]:g}) N",
                        "WARN",
                    )
                    push_active[i] = active

            backend.advance(zmp, force)
            reason = backend.fall_reason()
            if reason is not None:
                raise FallDetected(t + dt, reason)
            rec.maybe_flush(tick)
            if progress is not None and time.perf_counter() > next_progress:
                progress(t, n * dt)
                next_progress = time.perf_counter() + 1.0
    except FallDetected as fall:
        log.fell, log.fall_time, log.fall_reason = True, fall.time, fall.reason
        rec.event(fall.time, f"FALL: {fall.reason}", "ERROR")
    except KeyboardInterrupt as exc:
        log.interrupted = True
        _finish(log, rec, backend, wall0)
        exc.run_log = log
        raise
    except BipedDCMError as exc:
        # A solver failure on the robot is a fall of the run, reported with its time.
        t_fail = log.ticks * dt
        log.fell, log.fall_time = True, t_fail
        log.fall_reason = f"solver failure: {exc}"
        log.error = str(exc)
        rec.event(t_fail, f"FALL: {log.fall_reason}", "ERROR")
    _finish(log, rec, backend, wall0)
    return log


def _finish(log: RunLog, rec, backend, wall0: float) -> None:
    log.wall_time = time.perf_counter() - wall0
    try:
        log.extra.update(getattr(backend, "run_metrics", lambda: {})())
    finally:
        backend.close()
        rec.close(log.ticks)


def n_ticks_for(scenario: Scenario) -> int:
    """Ticks a scenario runs at most (plan plus settle)."""
    p = scenario.plan
    t_end = len(p.footsteps) * p.step_time + scenario.sim.settle
    return int(round(t_end / scenario.sim.dt)) + 1
