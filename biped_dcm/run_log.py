"""What a run produced: the per-tick table behind :class:`RunLog` and the run's stage
clocks."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from biped_dcm.planner import DcmPlan
from biped_dcm.scenario import Scenario

#: Columns of the per-tick table behind the RunLog arrays (and the plots).
COLUMNS = {
    "dcm_planned": slice(0, 2),
    "zmp_planned": slice(2, 4),
    "com_planned": slice(4, 6),
    "dcm_measured": slice(6, 8),
    "com_measured": slice(8, 11),
    "cop": slice(11, 13),
    "zmp_wanted": slice(13, 15),
    "zmp_command": slice(15, 17),
    "push_force": slice(17, 19),
    "dcm_true": slice(19, 21),
    "com_true": slice(21, 24),
}
N_COLUMNS = 24
#: Stages of a tick, in :attr:`RunLog.time_per_tick_us`.
STAGES = ("measure", "estimate", "controller", "ik", "wbc", "mujoco", "recording", "other")


@dataclass
class RunLog:
    """What a run produced, tick by tick (rows ``[0, ticks)`` are valid).

    ``time_per_tick_us`` holds the mean wall time of each stage of a tick [us]
    (:data:`STAGES`; ``ik``, ``wbc`` and ``mujoco`` are the backend's split of its
    ``advance``, when it reports one, else all of it is ``mujoco``; ``estimate`` is the
    state estimator's share of ``observe`` when the backend reports it (0 otherwise) and
    ``measure`` the rest of it; ``other`` is the rest of the tick: loop bookkeeping, fall
    check, timers).
    """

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
    #: The true DCM (2,) and COM (3,) per tick (MuJoCo's state on the robot, the
    #: simulation's on the point mass: the measured ones there), what a run is judged on;
    #: ``dcm_measured`` / ``com_measured`` are what the controller was given.
    dcm_true: np.ndarray
    com_true: np.ndarray
    fell: bool = False
    fall_time: float | None = None
    fall_reason: str | None = None
    fall_cause: str | None = None
    interrupted: bool = False
    #: The solver's message when a solver failure ended the run (a fall or, when no
    #: physical cause was found, an error of the run: then ``fell`` is False).
    error: str | None = None
    #: Why the run stopped before its end although it neither fell nor failed (an early
    #: stop asked by the caller of ``run_scenario``, e.g. a sweep), else ``None``.
    stopped_early: str | None = None
    wall_time: float = 0.0
    extra: dict = field(default_factory=dict)
    time_per_tick_us: dict = field(default_factory=dict)
    #: Per-tick physical judgements by the backend (the robot's: ``stance_slip`` [m],
    #: ``foot_tilt`` [rad], ``swing_impulse`` [N s], ``sole_overlap`` [m]); empty on the
    #: point mass.
    series: dict = field(default_factory=dict)
    #: With step adjustment, the scenario's plan (``plan`` is then the adapted one the
    #: run ended with); else None.
    plan_nominal: DcmPlan | None = None


def stage_times(log: RunLog, clocks: tuple) -> None:
    """Fill ``log.time_per_tick_us`` (and the backend's ``time_per_tick_us`` metric)."""
    n = max(log.ticks, 1)
    t_measure, t_control, t_advance, t_record = clocks
    split = log.extra.get("time_per_tick_us")  # the backend's split of advance [us]
    estimate = split.get("estimate", 0.0) * 1e-6 * n if split else 0.0
    us = {"measure": t_measure - estimate, "estimate": estimate, "controller": t_control}
    if split:
        for key in ("ik", "wbc", "mujoco"):
            us[key] = split.get(key, 0.0) * 1e-6 * n
    else:
        us.update(ik=0.0, wbc=0.0, mujoco=t_advance)
    us["recording"] = t_record
    us["other"] = max(log.wall_time - sum(us.values()), 0.0)
    log.time_per_tick_us = {k: 1e6 * us[k] / n for k in STAGES}
    if split:
        split.clear()
        split.update(log.time_per_tick_us)
