"""The position joint level (``[robot] joint_level = "position"``): the IK's joint
setpoint goes to the MJCF's own position servos, and a stabiliser realises the ZMP
command (the laws in :mod:`biped_dcm.robot.stabilizer` and
:mod:`biped_dcm.robot.reference_dynamics`).

Each tick, before the IK (:meth:`PositionServos.targets`), from the estimate only (the
joints, base, COM and the sensed sole loads; never MuJoCo's state):

- the CoP asked of the feet: the commanded ZMP plus the multibody offset of the
  setpoint motion (:class:`~biped_dcm.robot.reference_dynamics.SmoothSetpoint`: from
  the setpoint through a critically damped filter at :data:`SMOOTH_OMEGA`, at most
  :data:`OFFSET_MAX` per axis; over a contact switch the filter keeps its error to the
  setpoint), kept :data:`COP_MARGIN` inside the support polygon of the stance soles;
  its LIP ZMP is that CoP minus the offset;
- the IK's COM target, in every phase: the reference of
  :class:`~biped_dcm.robot.stabilizer.ComReference` (the LIP driven by the LIP ZMP,
  made from the estimate at the first tick and pulled towards it at :data:`COM_PULL`;
  in double support with the COM admittance on the measured CoP error) plus
  :data:`COM_FEEDBACK` times the reference minus the estimated COM, low-passed over
  :data:`COM_FEEDBACK_TAU`. The estimate enters the setpoint only through that pull and
  that filter, so that its tick-to-tick noise (0.14 mm in a walk) is not differentiated
  into the servos' velocity feed-forward and the multibody offset;
- one sole on the ground: that sole's CoP is the asked one (its ankle realises it, see
  below);
- both soles on the ground: the asked CoP is split over the two soles
  (:func:`~biped_dcm.robot.stabilizer.split_cop`) and the soles' setpoint heights
  differ by ``dz`` of :class:`~biped_dcm.robot.stabilizer.ForceDifference` (left up by
  ``dz/2``).

The swing sole moves horizontally over :data:`SWING_HORIZONTAL_FRACTION` of the swing
time (the backend gives it to its :class:`~biped_dcm.backends.mujoco_targets.Targets`).

Then the IK (eq. 39) turns the targets into joint angles, and :meth:`PositionServos.command`
sends each servo ``q_set = q_ref + (tau_static + kv v_ref) / kp`` (the static torques of
:class:`~biped_dcm.robot.reference_dynamics.StaticTorques`, the setpoint velocity), except
the ankles of the stance soles: they get ``q_set = q + (tau_ankle + kv q') / kp`` from the
estimated joint angle carried over the readings' latency (``q + latency q'``) and the
estimated velocity, so that the servo's force ``kp (q_set - q) - kv q'``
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
    SmoothSetpoint,
    StaticTorques,
)
from biped_dcm.robot.stabilizer import ComReference, ForceDifference, split_cop
from biped_dcm.robot.wbc import SwingTask
from biped_dcm.support import SupportPolygon

#: COM admittance gain [-] (:class:`~biped_dcm.robot.stabilizer.ComReference`), in
#: double support.
COM_ADMITTANCE = 0.2
#: Rate at which the COM reference is pulled towards the estimated COM state [1/s]
#: (:meth:`~biped_dcm.robot.stabilizer.ComReference.pull`): the reference, an unstable
#: pendulum, would run away from the robot. Each tick it takes ``1 - exp(-rate dt)``
#: (5 % at 1 ms) of the estimate's tick-to-tick noise. On the kinematic-inertial
#: estimate 20 1/s fell (tracking) and 150 1/s walked with more slip; 50 is kept.
COM_PULL = 50.0
#: COM position feedback [-]: the IK's COM target is the reference plus this times the
#: reference minus the estimated COM, low-passed over :data:`COM_FEEDBACK_TAU` (the
#: servos' compliance under the load, taken out; the same gain in single and double
#: support, so that the COM target does not jump at a contact switch). With 0 the
#: end-of-step section-4 walk's DCM error on the estimate is 14.3 mm RMS instead of 10.
COM_FEEDBACK = 5.0
#: Time constant of the low-pass filter on the COM feedback's error [s]: the servos'
#: sag is slow, the estimate's noise (0.14 mm from one tick to the next in a walk)
#: is not; the filter passes ``dt / tau`` (5 %) of a tick's noise.
COM_FEEDBACK_TAU = 0.02
#: Frequency of the critically damped filter the multibody offset is taken from [1/s]
#: (:class:`~biped_dcm.robot.reference_dynamics.SmoothSetpoint`, a lag of 2 / w = 20
#: ms): a difference quotient of the setpoint's angular momentum turned the estimate's
#: noise into an offset jumping by 39 mm a tick; 200 1/s walked as well on the
#: section-4 walks and worse on the fast walk and the pushes.
SMOOTH_OMEGA = 100.0
#: Largest multibody offset used, per axis [m] (beyond half a sole's length it asks a
#: CoP no sole can give).
OFFSET_MAX = 0.1
#: How far inside the support polygon the CoP asked of the feet stays [m] (the stance
#: ankles realise it to about a centimetre RMS: README, "The position joint level").
COP_MARGIN = 0.02
#: How far inside its sole each sole's share of a double-support CoP stays [m].
SOLE_MARGIN = 0.01
#: Share of the swing time in which the swing sole moves horizontally on this joint
#: level (:class:`~biped_dcm.backends.mujoco_targets.Targets`; the torque level's is
#: 0.85). The horizontal spline starts at its largest acceleration, ``6 d / T^2``, and
#: the stiff servos make the swing leg follow it: at 0.85 the fast walk's 0.3 m swings
#: start at 10 m/s^2, and the reaction's yaw moment turned the stance sole by ~18 mrad
#: each step (the kinematic-inertial estimate drifting 2.5 mm a step, the ZMP-CoP error
#: 29 mm RMS); 0.95 lowers that to 8 m/s^2 and still lets the sole come down over its
#: footprint (1.0 dragged landing soles 8-10 mm; 0.9 walked the fast walk at 12.1 mm DCM
#: error RMS, 0.95 at 7.2 mm, both before the offset filter's hold over contact
#: switches; with it 8.9 mm).
SWING_HORIZONTAL_FRACTION = 0.95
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
        latency: how old the estimate's joint readings are [s] (the stance ankles'
            angle is carried over it).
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
        self.smooth = SmoothSetpoint(robot, SMOOTH_OMEGA)
        self._offset = np.zeros(2)  # of the last tick's setpoint motion
        self._shares: dict[str, float] = {}
        self._soles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._low = model.actuator_ctrlrange[:, 0].copy()
        self._high = model.actuator_ctrlrange[:, 1].copy()
        # The servos' torque of the step just taken (MuJoCo's actuator force, updated in
        # place by mj_step2): what the judge compares with the motor limits.
        self._tau = data.actuator_force
        self.com: ComReference | None = None  # made at the first tick
        self.force_difference = ForceDifference()
        self._com_lag = np.zeros(2)  # the COM feedback's low-passed error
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
        cop = np.asarray(zmp, dtype=float)[:2] + self._offset
        cop = self._polygon(stance).clamp(cop, COP_MARGIN).zmp
        self._cop_asked[:] = cop
        p_lip = cop - self._offset
        if self.com is None:  # the first tick (of the weight shift): from the estimate
            self.com = ComReference(self.omega, COM_ADMITTANCE, est.com, est.com_vel)
        single = len(stance) == 1
        # The COM admittance in double support only: in single support the stance
        # ankle realises the CoP itself.
        self.com.update(p_lip, _NO_ZMP if single else est.cop - self._offset, dt)
        com_xy = self.com.pull(est.com, est.com_vel, COM_PULL, dt).copy()
        self._com_lag += -math.expm1(-dt / COM_FEEDBACK_TAU) * (
            (com_xy - est.com[:2]) - self._com_lag
        )
        com_xy += COM_FEEDBACK * self._com_lag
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
        tau = self.static.torques(q_ref, self._shares)[self._order]
        ff = tau + self._kv * v_ref[self._pin_v]
        ctrl = q_ref[self._pin_q] + ff / self._kp
        for side, tau_ankle in self.ankles.torques(est.q, self._soles).items():
            i = self._ankle_act[side]
            v_ankle = est.v[self._pin_v[i]]
            servo = tau_ankle + self._kv[i] * v_ankle
            # The reading is ``latency`` old; the servo acts on the joint's angle now.
            q_now = est.q[self._pin_q[i]] + self.latency * v_ankle
            ctrl[i] = q_now + servo / self._kp[i]
        ctrl = np.clip(ctrl, self._low, self._high)
        if not math.isfinite(float(ctrl.sum())):
            raise FloatingPointError("the joint setpoint is not finite")
        # A contact switch re-frames the IK (limb 1 changes, a landed sole's pose is
        # taken): the setpoint jumps by millimetres without moving, and the filter must
        # not turn that into an acceleration (the backend holds v_ref over it likewise).
        jump = self._last_stance is not None and stance != self._last_stance
        self._last_stance = stance
        offset = self.smooth.update(q_ref, self.dt, jump)
        self._offset = np.clip(offset, -OFFSET_MAX, OFFSET_MAX)
        return JointCommand(ctrl, self._tau, self._cop_asked.copy())
