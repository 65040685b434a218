"""The full robot: the 12-DoF biped in MuJoCo, at 1 kHz.

One tick, top to bottom (the loop runs the ZMP controller between :meth:`observe`
and :meth:`advance`; each line is one object with one job)::

    sensors.read_loads(data)                    # (last step) the soles' loads
    est   = estimator.update(t, sensors)        # base, joints, COM, DCM, CoP
    sup   = phase.update(t, est, estimator)     # step, stance feet, landings
    --- loop: p = controller.zmp(t, est.dcm, plan), clamped to phase.polygon()
    tgt   = targets.build(t, sup, est)          # stance / swing soles, COM
    q_ref = ik.solve_trusted(tgt ...)           # eq. 39
    u     = joint_level.command(est, q_ref, v_ref, sup.stance, p, tgt.swing)
    sim.apply(u.ctrl, push)                     # motors, the schedule's push
    sim.finish_step()                           # mj_step2
    sensors.read_loads(data); judge.update(...) # loads; MuJoCo's truth, judged
    sim.start_step()                            # mj_step1: the next tick's state

Modules: :mod:`~biped_dcm.backends.mujoco_estimate` (sensors, estimate),
:mod:`~biped_dcm.backends.mujoco_phase` (support phase, weight shift),
:mod:`~biped_dcm.backends.mujoco_targets`, :mod:`biped_dcm.robot.ik`,
:mod:`~biped_dcm.backends.mujoco_joint_level` (:mod:`biped_dcm.robot.wbc`),
:mod:`~biped_dcm.backends.mujoco_sim` (push, step),
:mod:`~biped_dcm.backends.mujoco_judge` (falls and physical metrics from MuJoCo's true
state, the only reader of it besides the estimator and the recording) and
:mod:`~biped_dcm.backends.mujoco_metrics`.

Before t = 0 the robot stands on its initial feet
(:func:`~biped_dcm.backends.mujoco_start.place_on_initial_feet`) and shifts its weight
(:class:`~biped_dcm.backends.mujoco_phase.WeightShift`): the same tick with both feet
in stance and a ZMP law of its own, neither judged nor timed.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin

from biped_dcm.backends.base import Measurement
from biped_dcm.backends.mujoco_estimate import (
    Estimate,
    Estimator,
    Sensors,
    make_estimator,
)
from biped_dcm.backends.mujoco_joint_level import JointLevel, TorqueQP
from biped_dcm.backends.mujoco_judge import (
    LOW_BODY_HEIGHT,
    PELVIS_MIN_HEIGHT,
    TRUNK_MAX_TILT,
    FallCriteria,
    PhysicalJudge,
    true_state,
)
from biped_dcm.backends.mujoco_metrics import RunMetrics
from biped_dcm.backends.mujoco_phase import (
    DOUBLE_SUPPORT,
    TOUCHDOWN_FORCE,
    Support,
    SupportPhase,
    WeightShift,
    late_in_swing,
)
from biped_dcm.backends.mujoco_position import SWING_HORIZONTAL_FRACTION as POSITION_SWING
from biped_dcm.backends.mujoco_position import PositionServos
from biped_dcm.backends.mujoco_sim import MujocoSim, push_bodies
from biped_dcm.backends.mujoco_start import place_on_initial_feet
from biped_dcm.backends.mujoco_stepping import SoleClearance, follow_plan
from biped_dcm.backends.mujoco_targets import SWING_HORIZONTAL_FRACTION as TORQUE_SWING
from biped_dcm.backends.mujoco_targets import Targets
from biped_dcm.backends.mujoco_view import DRAW_EVERY, RobotChannels
from biped_dcm.gait import SIDES, GaitSchedule, gait_schedule
from biped_dcm.planner import DcmPlan
from biped_dcm.pushes import TickPush
from biped_dcm.robot.ik import WholeBodyIK
from biped_dcm.robot.limits import joint_level_limits
from biped_dcm.robot.model import robot_model
from biped_dcm.robot.wbc import CMP_WEIGHT, WbcGains, WholeBodyController
from biped_dcm.scenario import Scenario
from biped_dcm.support import SupportPolygon

__all__ = [
    "DRAW_EVERY",
    "LOW_BODY_HEIGHT",
    "PELVIS_MIN_HEIGHT",
    "TOUCHDOWN_FORCE",
    "TRUNK_MAX_TILT",
    "MujocoBackend",
    "push_bodies",
]


def reading_age(sensing, dt: float) -> float:
    """How old the joint readings of the estimate are [s]: the sensors' latency on the
    kinematic-inertial estimator, none on MuJoCo's state."""
    if sensing.estimator == "ground_truth":
        return 0.0
    return sensing.latency_ticks(dt) * dt


#: Where the IK stops short of its 10 um / 10 urad tolerances (its iteration limit, or
#: no more decrease: a target at the edge of the leg's reach), its last iterate is still
#: the tick's setpoint if it is within 1 mm of the COM and swing-sole targets and
#: 0.01 rad of the orientations (counted in ``metrics.ik_unconverged_ticks``); beyond
#: that the IK's error ends the run. The joint level tracks the setpoint to millimetres
#: anyway: the run is judged on what the robot then does, not on the IK's last digits.
IK_ACCEPT = (1e-3, 1e-2)  # [m], [rad]


#: The CMP strategy asks for angular momentum only while the estimated DCM is at least this
#: far from the plan's [m]: a push, not the ZMP the controller wants outside the soles in
#: a walk on its plan (the fast walk under tracking wants ZMPs 75-177 mm outside them on
#: 30 % of its ticks; its DCM stays within 10.3 mm of the plan). Without the gate that
#: walk, with step adjustment on, followed its plan at 7.5 mm RMS and moved a footprint
#: 18.7 mm (5.8 mm and none with it); the robot's 16 stepping margins 268.5 -> 266.5 N s
#: with it (261 at 30 mm, 3 below goal; 272.5 at 15 mm, but then the strategy acted on 6
#: and 44 ticks of the unpushed fast walk and heavily sensed walk, none at 20 mm).
CMP_DCM_GATE = 0.02


class MujocoBackend:
    """The robot world behind the loop's :class:`~biped_dcm.backends.base.Backend` interface.

    The tick's stages are public attributes: :attr:`sensors`, :attr:`estimator`,
    :attr:`phase`, :attr:`targets`, :attr:`ik`, :attr:`joint_level` (:attr:`wbc` its
    QP), :attr:`sim`, :attr:`judge`, :attr:`falls`, :attr:`metrics`. :attr:`q_ref`,
    :attr:`v_ref` hold the last joint setpoint, :attr:`estimate` the last estimate.
    """

    name = "mujoco"

    def __init__(self, scenario: Scenario, plan: DcmPlan) -> None:
        self.scenario = scenario
        self.plan = plan
        self.dt = scenario.sim.dt
        self.omega = plan.omega
        rs = scenario.robot_resolved  # the defaults that follow [stepping] filled in
        self.robot = robot_model()
        self.sim = MujocoSim(scenario)
        self.model, self.data = m, d = self.sim.model, self.sim.data
        sole_geom = {side: m.geom(f"{side}_sole_box").id for side in SIDES}
        self.sole_site = {side: m.site(f"{side}_sole").id for side in SIDES}
        length, width = self.robot.sole_size  # the MJCF's sole boxes
        self.sole_half = (0.5 * length, 0.5 * width)
        self.pelvis = self.sim.pelvis
        self.gait: GaitSchedule = gait_schedule(plan, rs.stance_width)

        # The tick's stages, in their order.
        self.sensors = Sensors(m, sole_geom)
        self.estimator: Estimator = make_estimator(
            scenario.sensing, m, d, self.robot, self.omega, self.sole_site, self.dt
        )
        self._true_touchdowns: list[tuple] = []
        self.phase = SupportPhase(self.gait, self.robot.sole_size)
        self.targets = Targets(
            self.gait, self.phase, scenario.model.com_height, rs.swing_clearance,
            TORQUE_SWING if rs.joint_level == "torque" else POSITION_SWING,
        )  # fmt: skip
        self.ik = WholeBodyIK(
            self.robot, accept_tolerance=IK_ACCEPT[0], accept_rotation_tolerance=IK_ACCEPT[1]
        )
        self._cmp = rs.cmp_strategy and rs.joint_level == "torque"
        self.wbc = WholeBodyController(
            self.robot, self.sole_half,
            WbcGains(
                kp=rs.kp, kd=rs.kd, contact_weight=rs.contact_weight,
                momentum_weight=CMP_WEIGHT if self._cmp else 0.0,
            ),
            lip_exact=rs.multibody_offset,
            dt=self.dt, limits=joint_level_limits(m, self.robot),
        )  # fmt: skip
        self.joint_level: JointLevel = (
            TorqueQP(self.wbc)
            if rs.joint_level == "torque"
            else PositionServos(
                m, d, self.robot, self.omega, self.dt, self.sole_half, self.phase,
                latency=reading_age(scenario.sensing, self.dt),
            )
        )  # fmt: skip
        self.judge = PhysicalJudge(m, self.sole_site, self.sole_half, self.dt)
        self.falls = FallCriteria(m)
        self.metrics = RunMetrics()
        self.clearance = SoleClearance(m, (sole_geom["left"], sole_geom["right"]))

        self._wanted: np.ndarray | None = None  # want_zmp's, for the CMP strategy
        self.t = 0.0
        self.tick = 0
        self.q_ref: np.ndarray | None = None
        self.v_ref = np.zeros(self.robot.pin_model.nv)
        self.estimate: Estimate | None = None
        self._last_stance: tuple[str, ...] = DOUBLE_SUPPORT.stance  # of the last tick run
        self._fall_cause: str | None = None
        #: The robot's recording channels (made by :meth:`register_channels`).
        self.channels: RobotChannels | None = None

        self._stand()
        self._shift_weight()

    @property
    def touchdowns(self) -> list[tuple]:
        """The run's landings (:attr:`SupportPhase.touchdowns`), each at the sole's true
        position when it landed (the phase itself keeps the estimated pose it controls with)."""
        return self._true_touchdowns

    # ------------------------------------------------------------------ before t = 0
    def _stand(self) -> None:
        """Stand on the initial feet (:func:`place_on_initial_feet`), at rest; the
        estimator and the support phase start there."""
        d = self.data
        place_on_initial_feet(
            self.model, d, self.gait, self.sole_site, self.scenario.robot.stance_width,
            self.ik, self.robot, self.pelvis,
        )  # fmt: skip
        reset = getattr(self.estimator, "reset", None)
        if reset is not None:
            reset(d)  # the estimator starts where the robot was placed, at rest
        for side in SIDES:
            self.phase.land(side, self.estimator.sole_pose(side))
        self.q_ref = self.robot.qpos_mj_to_pin(d.qpos)
        self.sim.start_step()

    def _shift_weight(self) -> None:
        """The weight shift (``robot.weight_shift`` seconds, simulated, before t = 0 and
        not part of the run's timeline): the DCM from between the feet to the plan's DCM
        at t = 0, under the same joint level, both feet in stance. The estimator is updated
        once a tick, as in the run: the first tick's estimate also gives the shift's start."""
        est = self.estimator.update(0.0, self.sensors)
        shift = WeightShift(
            est.dcm,
            self.plan.sample(0.0).dcm,
            self.scenario.robot.weight_shift,
            self.dt,
            self.omega,
            self.phase.polygon_of(DOUBLE_SUPPORT.stance),
        )
        for i in range(shift.ticks):
            if i > 0:
                est = self.estimator.update(0.0, self.sensors)
            self._tick(shift.zmp(i, est.dcm), None, est, DOUBLE_SUPPORT, judged=False)

    # ------------------------------------------------------------------ Backend API
    def observe(self) -> Measurement:
        """Sense, estimate and update the support phase for the current time (the one
        step of a tick that changes the backend before the controller runs)."""
        c0 = time.perf_counter()
        est = self.estimator.update(self.t, self.sensors)
        self.metrics.time_estimate(time.perf_counter() - c0)
        landed = len(self.phase.touchdowns)
        self.phase.update(self.t, est, self.estimator)
        self.estimate = est
        d = self.data  # the truth, to judge the estimate (and the landings) only
        if len(self.phase.touchdowns) > landed:
            for t, side, index, _, planned in self.phase.touchdowns[landed:]:
                true = d.site_xpos[self.sole_site[side]].copy()
                self._true_touchdowns.append((t, side, index, true, planned))
        self._truth, self._true_quat = true_state(
            self.model, d, self.pelvis, self.omega, self.t, self.sensors.contacts.cop
        )
        return est

    def truth(self) -> Measurement:
        """MuJoCo's whole-body COM, its velocity, the DCM from them and the CoP of the
        soles' contact forces at the last :meth:`observe` (to judge; never the
        controller's)."""
        return self._truth

    def measure(self) -> Measurement:
        """The last :meth:`observe`'s estimate (no side effects)."""
        return self.estimate

    def support_polygon(self) -> SupportPolygon:
        return self.phase.polygon()

    def landed_position(self, side: str) -> np.ndarray:
        """Where the ``side`` sole last landed (2,) [m], as the estimator placed it (the
        support phase's stance reference), not where the plan put it."""
        return self.phase.landed_arrays[side][1][:2].copy()

    def want_zmp(self, wanted: np.ndarray) -> None:
        """The controller's ZMP before the clamp (``[robot] cmp_strategy``: the next
        :meth:`advance` asks the whole-body QP for the angular momentum rate that puts the
        CMP there)."""
        self._wanted = wanted

    def advance(self, zmp: np.ndarray, push: TickPush) -> None:
        support = self.phase.current
        self._last_stance = support.stance
        self._tick(np.asarray(zmp, dtype=float), push, self.estimate, support, judged=True)
        self.tick += 1
        self.t = self.tick * self.dt

    def _tick(
        self, zmp: np.ndarray, push: TickPush | None, est: Estimate, support: Support, judged: bool
    ) -> None:
        """Targets -> IK -> joint level -> push -> one MuJoCo step, for ``support`` at the
        estimate ``est``. ``judged``: a tick of the run (judged, timed, its time in IK
        errors), not of the weight shift."""
        t = self.t if judged else None
        c0 = time.perf_counter()
        tgt = self.targets.build(self.t, support, est)
        tgt = self.joint_level.targets(tgt, est, support.stance, zmp)
        res = self.ik.solve_trusted(
            tgt.stance, *tgt.stance_pose, tgt.com, *tgt.swing_pose, self.q_ref, t
        )
        q_ref = res.q
        if judged:
            self.metrics.ik(res)
        if support.changed:
            # A contact switch moves the IK's reference frames by millimetres: hold the
            # setpoint velocity over it instead of differentiating the jump.
            v_ref = self.v_ref
        else:
            v_ref = pin.difference(self.robot.pin_model, self.q_ref, q_ref) / self.dt
        self.q_ref, self.v_ref = q_ref, v_ref
        c1 = time.perf_counter()

        if self._cmp:
            offset = self._wanted - zmp if judged and self._wanted is not None else None
            if offset is not None and offset[0] == 0.0 and offset[1] == 0.0:
                offset = None  # the clamp took nothing off
            if offset is not None:  # the plan's DCM only on the ticks the clamp cut
                e = est.dcm - self.plan.dcm(self.t)
                if math.hypot(e[0], e[1]) < CMP_DCM_GATE:
                    offset = None  # on its plan: nothing to catch
            self.wbc.want_cmp(offset)
        u = self.joint_level.command(est, q_ref, v_ref, support.stance, zmp, tgt.swing)
        c2 = time.perf_counter()

        self.sim.apply(u.ctrl, push)
        self.sim.finish_step()
        self.sensors.read_loads(self.data)
        if judged:
            loads = self.sensors.contacts
            late = support.landing_late  # its load is its landing
            if late is None and late_in_swing(support.step, self.t):
                late = support.step.swing
            self.judge.update(self.data, support.stance, loads.foot_fz, u.tau, late)
            self.clearance.update(self.data)
            self.metrics.cop(support.stance, loads.cop, u.cop, zmp)
        self.sim.start_step()
        if judged:
            self.metrics.time(c1 - c0, c2 - c1, time.perf_counter() - c2)

    def fall_reason(self) -> str | None:
        fall = self.falls.check(self.data)
        if fall is None:
            return None
        self._fall_cause, reason = fall
        return reason

    def replan(self, plan: DcmPlan) -> None:
        """Follow a plan re-made by step adjustment (:func:`follow_plan`)."""
        follow_plan(self, plan)

    def explain_fall(self, detail: str, criterion: bool) -> tuple[str, str]:
        """``(cause, reason)`` of a fall, judged from MuJoCo's true state: the physical
        cause (a sole tipping, the COM outside the loaded soles, a joint at its limit) with
        ``detail`` (the fall criterion that fired, or the solver's message) in brackets.
        Without a physical finding the cause is the criterion's (``criterion``: one of
        :meth:`fall_reason`'s fired), or ``"solver"``."""
        d = self.data
        com_xy = d.subtree_com[self.pelvis, :2]
        loads = self.sensors.contacts.foot_fz
        found = self.judge.diagnose(d, self._last_stance, loads, com_xy)
        fired = (self._fall_cause or "fall") if criterion else "solver"
        self._fall_cause = None
        if not found:
            return fired, detail
        return found[0][0], "; ".join(text for _, text in found) + f" ({detail})"

    # ------------------------------------------------------------------ recording, results
    def register_channels(self, recorder) -> None:
        self.channels = RobotChannels(recorder, self.model, self.robot, self.omega, self.pelvis)

    def record(self, recorder, tick: int) -> None:
        est = self.estimator
        self.channels.record(
            tick, self.data, self.sensors.contacts.foot_fz, self.estimate, self._truth,
            self._true_quat, est.contact, est.reading,
        )  # fmt: skip

    def run_metrics(self) -> dict:
        return {
            **self.metrics.result(self._true_touchdowns),
            **self.judge.metrics(),
            **self.clearance.metrics(),
            **self._estimate_errors().metrics(),
            "time_per_tick_us": self.metrics.time_per_tick_us(self.tick),
        }

    def _estimate_errors(self):
        """The estimate's errors over the ticks recorded (all of them derived first)."""
        self.channels.estimate.derive()
        return self.channels.estimate.errors

    def run_series(self) -> dict[str, np.ndarray]:
        """Per-tick physical judgements of the run (:meth:`PhysicalJudge.series`, and
        the soles' overlap, :meth:`SoleClearance.series`)."""
        return {**self.judge.series(), **self.clearance.series()}

    def close(self) -> None:
        if self.channels is not None:
            self.channels.estimate.derive()
