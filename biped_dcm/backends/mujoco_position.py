"""The position joint level (``[robot] joint_level = "position"``): the IK's joint
setpoint goes to the MJCF's own position servos, and a stabiliser realises the ZMP
command (the laws in :mod:`biped_dcm.robot.stabilizer` and
:mod:`biped_dcm.robot.reference_dynamics`).

Each tick, before the IK (:meth:`PositionServos.targets`), from the estimate only (the
joints, base, COM and the sensed sole loads; never MuJoCo's state):

- the CoP asked of the feet: the commanded ZMP plus the multibody offset of the last
  setpoint motion (:class:`~biped_dcm.robot.reference_dynamics.MultibodyOffset`, at most
  :data:`OFFSET_MAX` per axis), kept :data:`COP_MARGIN` inside the support polygon of the
  stance soles; its LIP ZMP is that CoP minus the offset;
- one sole on the ground: that sole's CoP is the asked one, and the IK's COM target is
  the estimated COM (as on the torque level): the COM is moved by the CoP the stance
  ankle realises, not by the joints;
- both soles on the ground: the legs form a closed chain, so the COM is moved by the
  joints: the IK's COM target is the reference of
  :class:`~biped_dcm.robot.stabilizer.ComReference` (the LIP driven by the LIP ZMP, with
  the COM admittance on the measured CoP error; restarted from the estimate at each
  double support and pulled towards it at :data:`COM_PULL`) plus :data:`COM_FEEDBACK`
  times the reference minus the estimated COM;
  the asked CoP is split over the two soles (:func:`~biped_dcm.robot.stabilizer.split_cop`)
  and the soles' setpoint heights differ by ``dz`` of
  :class:`~biped_dcm.robot.stabilizer.ForceDifference` (left up by ``dz/2``).

Then the IK (eq. 39) turns the targets into joint angles, and :meth:`PositionServos.command`
sends each servo ``q_set = q_ref + (tau_static + kv v_ref) / kp`` (the static torques of
:class:`~biped_dcm.robot.reference_dynamics.StaticTorques`, the setpoint velocity), except
the ankles of the stance soles: they get ``q_set = q + (tau_ankle + kv q') / kp`` from the
estimated joint angle and velocity, so that the servo's force ``kp (q_set - q) - kv q'``
is ``tau_ankle`` of :class:`~biped_dcm.robot.reference_dynamics.AnkleTorques`, the torque
that puts the sole's CoP where it is asked (the sole's force taken as its share of
``m g`` vertically and of ``m w^2 (c - p_lip)`` horizontally). The servos are the MJCF's,
unchanged: kp 6000 N m/rad and kv 60 N m s/rad at hips and knees, 4000 and 30 at the
ankles; forces inside each actuator's forcerange, setpoints inside the joint range.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from biped_dcm.backends.mujoco_estimate import Estimate
from biped_dcm.backends.mujoco_joint_level import JointCommand
from biped_dcm.backends.mujoco_phase import SupportPhase
from biped_dcm.backends.mujoco_targets import TickTargets
from biped_dcm.lip import GRAVITY
from biped_dcm.robot.model import SIDES, RobotModel
from biped_dcm.robot.reference_dynamics import (
    AnkleTorques,
    MultibodyOffset,
    SmoothSetpoint,
    StaticTorques,
)
from biped_dcm.robot.stabilizer import ComReference, ForceDifference, split_cop
from biped_dcm.robot.wbc import SwingTask
from biped_dcm.support import SupportPolygon

#: COM admittance gain [-] (:class:`~biped_dcm.robot.stabilizer.ComReference`).
COM_ADMITTANCE = 0.2
#: Rate at which the double support's COM reference is pulled towards the estimated COM
#: state [1/s] (:meth:`~biped_dcm.robot.stabilizer.ComReference.pull`): without it the
#: reference, an unstable pendulum, runs away from the robot whenever one sole carries
#: the load alone (the final double support: the COM target 60 mm off after 1 s, the
#: barely loaded sole dragged 10 mm); 20 and 150 1/s walked about as well, 400 and more
#: raised the end-of-step walk's DCM error to 16-20 mm RMS.
COM_PULL = 50.0
#: COM position feedback in double support [-]: the IK's COM target is the reference
#: plus this times the reference minus the estimated COM (the servos' compliance under
#: the support exchange's load, taken out; with 0 the end-of-step section-4 walk's DCM
#: error is 13.3 mm RMS instead of 7.2, with 2 9.3 mm).
COM_FEEDBACK = 5.0
#: Largest multibody offset used, per axis [m]: at contact switches the IK's re-solve
#: jolts the setpoint velocity and with it the angular momentum; beyond half a sole's
#: length an offset is that jolt, not the motion's.
OFFSET_MAX = 0.1
#: How far inside the support polygon the CoP asked of the feet stays [m] (the stance
#: ankles realise it to about a centimetre RMS: README, "The position joint level").
COP_MARGIN = 0.02
#: How far inside its sole each sole's share of a double-support CoP stays [m].
SOLE_MARGIN = 0.01
COM_FEEDBACK_TAU = 0.02
COM_FEEDBACK_SS = 5.0
FEEDBACK_RAMP = 0.02
SS_INPUT = "command"
SMOOTH_OMEGA = 100.0
VFF_SMOOTH = False
OFFSET_SMOOTH = True
LATENCY_COMP = 1.0
JUMP_HOLD = True
MEASURED_LOAD = False
ZMP_TAU = 0.0
_NO_ZMP = np.full(2, np.nan)


class PositionServos:
    """The MJCF's position servos as the joint level, with the stabiliser (module doc).

    Args:
        model, data: the scene, its servos as in the MJCF (``MujocoSim`` with
            ``joint_level = "position"``).
        robot: the robot model (joint addresses, mass).
        omega: the LIP's natural frequency [1/s].
        dt: the tick [s].
        sole_half: half length and width of a sole [m].
        phase: the support phase (where the soles landed: the support polygons).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        robot: RobotModel,
        omega: float,
        dt: float,
        sole_half: tuple[float, float],
        phase: SupportPhase,
        latency: float = 0.0,
    ) -> None:
        self.omega = omega
        self.latency = latency
        self.dt = dt
        self.sole_half = sole_half
        self.weight = robot.total_mass * GRAVITY
        # Actuator i drives the joint at Pinocchio q index _pin_q[i].
        joint_of = {int(model.actuator_trnid[i, 0]): i for i in range(model.nu)}
        names = [model.joint(j).name for j in sorted(joint_of, key=joint_of.get)]
        order = [robot.joint_names.index(n) for n in names]
        self._pin_q = np.asarray(robot.pin_idx_q)[order]
        self._order = np.asarray(order)
        self._pin_v = np.asarray(robot.pin_idx_v)[order]
        self._kp = model.actuator_gainprm[:, 0].copy()
        self._kv = -model.actuator_biasprm[:, 2].copy()
        # The actuators of (ankle pitch, ankle roll) of each side, AnkleTorques' order.
        self._ankle_act = {
            side: np.array([names.index(f"{side}_ankle_{n}") for n in ("pitch", "roll")])
            for side in SIDES
        }
        self.static = StaticTorques(robot)
        self.ankles = AnkleTorques(robot)
        self.offset = MultibodyOffset(robot, dt)
        self.smooth = SmoothSetpoint(robot, SMOOTH_OMEGA)
        self._offset = np.zeros(2)  # of the last tick's setpoint motion
        self._shares: dict[str, float] = {}
        self._soles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._low = model.actuator_ctrlrange[:, 0].copy()
        self._high = model.actuator_ctrlrange[:, 1].copy()
        # The servos' torque of the step just taken (MuJoCo's actuator force, updated in
        # place by mj_step2): what the judge compares with the motor limits.
        self._tau = data.actuator_force
        self.com: ComReference | None = None  # of the running double support
        self.force_difference = ForceDifference()
        self._com_lag = np.zeros(2)
        self._fb_gain = 0.0
        self._zmp: np.ndarray | None = None
        self._last_stance: tuple[str, ...] | None = None
        self._cop_asked = np.zeros(2)
        self._landed = phase.landed
        self._polygon_of = phase.polygon_of
        self._polygon_key: tuple | None = None
        self._polygon_cache: SupportPolygon | None = None

    def targets(
        self, tgt: TickTargets, est: Estimate, stance: tuple[str, ...], zmp: np.ndarray
    ) -> TickTargets:
        """The stabilised targets of the tick (module doc), from the estimate only; keeps
        each stance sole's CoP and force for :meth:`command`."""
        dt = self.dt
        rot_1, pos_1 = tgt.stance_pose
        rot_2, pos_2 = tgt.swing_pose
        zmp = np.asarray(zmp, dtype=float)[:2]
        if ZMP_TAU > 0.0:
            if self._zmp is None:
                self._zmp = zmp.copy()
            self._zmp += -math.expm1(-dt / ZMP_TAU) * (zmp - self._zmp)
            zmp = self._zmp
        cop = zmp + self._offset
        cop = self._polygon(stance).clamp(cop, COP_MARGIN).zmp
        self._cop_asked[:] = cop
        p_lip = cop - self._offset
        if self.com is None:  # the first tick (of the weight shift): from the estimate
            self.com = ComReference(self.omega, COM_ADMITTANCE, est.com, est.com_vel)
            self._com_lag[:] = 0.0
        single = len(stance) == 1
        if single and SS_INPUT == "measured" and not np.isnan(est.cop[:2]).any():
            self.com.update(est.cop[:2] - self._offset, _NO_ZMP, dt)
        elif single:
            self.com.update(p_lip, _NO_ZMP, dt)
        else:
            self.com.update(p_lip, est.cop - self._offset, dt)
        com_xy = self.com.pull(est.com, est.com_vel, COM_PULL, dt).copy()
        # The reference minus the estimated COM, low-passed (the servos' slow sag
        # under the load; the estimate's tick-to-tick noise filtered out).
        self._com_lag += -math.expm1(-dt / COM_FEEDBACK_TAU) * (
            (com_xy - est.com[:2]) - self._com_lag
        )
        gain = COM_FEEDBACK_SS if single else COM_FEEDBACK
        self._fb_gain += -math.expm1(-dt / FEEDBACK_RAMP) * (gain - self._fb_gain)
        com_xy += self._fb_gain * self._com_lag
        com = np.array([com_xy[0], com_xy[1], tgt.com[2]])
        if single:
            self.force_difference.relax(dt)
            split = {stance[0]: (cop, 1.0)}
        else:
            left_is_1 = tgt.stance == "left"
            left, right = (pos_1, pos_2) if left_is_1 else (pos_2, pos_1)
            on_left, on_right = split_cop(cop, left, right, self.sole_half, SOLE_MARGIN)
            split = {"left": on_left, "right": on_right}
            fz_left, fz_right = est.foot_fz.tolist()
            dz = self.force_difference.update(cop, left, right, fz_left, fz_right, dt)
            half = 0.5 * dz if left_is_1 else -0.5 * dz  # on limb 1's sole
            pos_1 = pos_1 + np.array([0.0, 0.0, half])
            pos_2 = pos_2 + np.array([0.0, 0.0, -half])
        # Each sole's force: its share of the weight and of the LIP's horizontal force.
        f_xy = self.weight / GRAVITY * self.omega**2 * (est.com[:2] - p_lip)
        self._shares = {side: share for side, (_, share) in split.items()}
        if MEASURED_LOAD:
            loads = dict(zip(SIDES, est.foot_fz.tolist()))
            self._soles = {
                side: (c, max(loads[side], 0.0) / self.weight * np.array([f_xy[0], f_xy[1], self.weight]))
                for side, (c, share) in split.items()
            }
        else:
            self._soles = {
                side: (c, share * np.array([f_xy[0], f_xy[1], self.weight]))
                for side, (c, share) in split.items()
            }
        return TickTargets(tgt.stance, (rot_1, pos_1), com, (rot_2, pos_2), tgt.swing)

    def _polygon(self, stance: tuple[str, ...]) -> SupportPolygon:
        """The support polygon of the ``stance`` soles where they landed (kept while
        neither the stance nor a landing changes)."""
        key = (stance, *(self._landed[side].translation.tobytes() for side in stance))
        if key != self._polygon_key:
            self._polygon_cache = self._polygon_of(stance)
            self._polygon_key = key
        return self._polygon_cache

    def command(
        self,
        est: Estimate,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        stance: tuple[str, ...],
        zmp: np.ndarray,
        swing: SwingTask | None,
    ) -> JointCommand:
        """The joint setpoints [rad] to the servos (module doc), inside their ctrlrange;
        the CoP asked of the feet as :attr:`JointCommand.cop`."""
        jump = JUMP_HOLD and self._last_stance is not None and stance != self._last_stance
        self._last_stance = stance
        offset = self.smooth.update(q_ref, self.dt, jump)
        v_ff = self.smooth.v if VFF_SMOOTH else v_ref
        tau = self.static.torques(q_ref, self._shares)[self._order]
        ff = tau + self._kv * v_ff[self._pin_v]
        ctrl = q_ref[self._pin_q] + ff / self._kp
        for side, tau_ankle in self.ankles.torques(est.q, self._soles).items():
            i = self._ankle_act[side]
            v_ankle = est.v[self._pin_v[i]]
            servo = tau_ankle + self._kv[i] * v_ankle
            q_now = est.q[self._pin_q[i]] + LATENCY_COMP * self.latency * v_ankle
            ctrl[i] = q_now + servo / self._kp[i]
        ctrl = np.clip(ctrl, self._low, self._high)
        if not math.isfinite(float(ctrl.sum())):
            raise FloatingPointError("the joint setpoint is not finite")
        if not OFFSET_SMOOTH:
            offset = self.offset.update(q_ref, v_ref)
        self._offset = np.clip(offset, -OFFSET_MAX, OFFSET_MAX)
        return JointCommand(ctrl, self._tau, self._cop_asked.copy())
