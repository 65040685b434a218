"""The position joint level (``[robot] joint_level = "position"``): the IK's joint
setpoint goes to the MJCF's own position servos, and a stabiliser on the sole force
sensors realises the ZMP command (:mod:`biped_dcm.robot.stabilizer`).

Each tick, before the IK (:meth:`PositionServos.targets`), the stabiliser rewrites the
tick's targets from the estimate (the sensed sole loads and CoP, never MuJoCo's state):

- the CoP asked of the feet: the commanded ZMP plus the multibody offset of the last
  setpoint motion (:class:`~biped_dcm.robot.reference_dynamics.MultibodyOffset`, at most
  :data:`OFFSET_MAX`), kept :data:`COP_MARGIN` inside the support polygon of the stance
  soles;
- COM: the reference of :class:`~biped_dcm.robot.stabilizer.ComReference` (the LIP
  driven by that CoP minus the offset, with the COM admittance on the measured CoP
  error), plus :data:`COM_FEEDBACK` times the reference minus the estimated COM, at the
  plan's height;
- both feet on the ground: the soles' setpoint heights ``+-dz/2`` of
  :class:`~biped_dcm.robot.stabilizer.ForceDifference` (left up by ``dz/2``);
- one foot on the ground: its sole's setpoint turned by
  :class:`~biped_dcm.robot.stabilizer.AnkleAdmittance` on its CoP error.

Then the IK (eq. 39) turns the targets into joint angles, and :meth:`PositionServos.command`
sends ``q_set = q_ref + (tau_static + kv v_ref) / kp`` to the servos (the static torques of
:class:`~biped_dcm.robot.reference_dynamics.StaticTorques`, the setpoint velocity):
force = kp (q_set - q) - kv q' inside each actuator's
forcerange (the MJCF's gains, unchanged: kp 6000 N m/rad and kv 60 N m s/rad at hips and
knees, 4000 and 30 at the ankles; the setpoint kept inside the joint range, the
actuators' ctrlrange).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from biped_dcm.backends.mujoco_estimate import Estimate
from biped_dcm.backends.mujoco_joint_level import JointCommand
from biped_dcm.backends.mujoco_phase import SupportPhase
from biped_dcm.backends.mujoco_targets import TickTargets
from biped_dcm.robot.model import RobotModel
from biped_dcm.robot.reference_dynamics import MultibodyOffset, StaticTorques
from biped_dcm.robot.stabilizer import (
    AnkleAdmittance,
    ComObserver,
    ComReference,
    ForceDifference,
    load_share,
    tilt,
)
from biped_dcm.robot.wbc import SwingTask
from biped_dcm.support import SupportPolygon

#: COM admittance gain [-] (:class:`~biped_dcm.robot.stabilizer.ComReference`).
COM_ADMITTANCE = 0.2
#: COM position feedback [-]: the IK's COM target is the reference plus this times the
#: reference minus the estimated COM (the body's tilt on its soles, which the IK does not
#: see, taken out; lower gains let the robot tip at the support exchanges, a filtered
#: error makes the loop oscillate).
COM_FEEDBACK = 5.0
#: Largest multibody offset used, per axis [m]: at contact switches the IK's re-solve
#: jolts the setpoint velocity and with it the angular momentum; beyond half a sole's
#: length an offset is that jolt, not the motion's.
OFFSET_MAX = 0.1
#: How far inside the support polygon the CoP asked of the feet stays [m]: the CoP the
#: robot realises departs from the asked one by some centimetres (the body's tilt on its
#: soles, the offset's lag), and a realised CoP at an edge tips the sole.
COP_MARGIN = 0.045
import os as _os
_E = {k[3:]: float(v) for k, v in _os.environ.items() if k.startswith("PX_")}
COM_ADMITTANCE = _E.get("ADM", COM_ADMITTANCE)
COM_FEEDBACK = _E.get("FB", COM_FEEDBACK)
OFFSET_MAX = _E.get("OFFMAX", OFFSET_MAX)
COP_MARGIN = _E.get("MARGIN", COP_MARGIN)
MODE = _E.get("MODE", 0.0)
FOOT_MARGIN = _E.get("FMARGIN", 0.01)
FZMODE = _E.get("FZMODE", 0.0)
OFFDS = _E.get("OFFDS", 1.0)
LAND_ZONE = _E.get("LZONE", 0.02)
LAND_DEPTH = _E.get("LDEPTH", 0.0)
LAND_SPEED = _E.get("LSPEED", 0.0)
LAND_MAX = 0.02
FBTAU = _E.get("FBTAU", 0.0)
KINCOM = _E.get("KINCOM", 0.0) == 1.0
LAT = _E.get("LAT", 0.0)
WSFB = _E.get("WSFB", 1.0) == 1.0
OBS = _E.get("OBS", 0.0)
FD3 = _E.get("FD3", 0.0) == 1.0


class PositionServos:
    """The MJCF's position servos as the joint level, with the stabiliser (module doc).

    Args:
        model, data: the scene, its servos as in the MJCF (``MujocoSim`` with
            ``joint_level = "position"``).
        robot: the robot model (joint addresses).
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
    ) -> None:
        self.omega = omega
        self.dt = dt
        self.sole_half = sole_half
        # Actuator i drives the joint at Pinocchio q index _pin_q[i].
        joint_of = {int(model.actuator_trnid[i, 0]): i for i in range(model.nu)}
        names = [model.joint(j).name for j in sorted(joint_of, key=joint_of.get)]
        order = [robot.joint_names.index(n) for n in names]
        self._pin_q = np.asarray(robot.pin_idx_q)[order]
        self._order = np.asarray(order)
        self._pin_v = np.asarray(robot.pin_idx_v)[order]
        self._kp = model.actuator_gainprm[:, 0].copy()
        self._kv = -model.actuator_biasprm[:, 2].copy()
        self.static = StaticTorques(robot)
        self.offset = MultibodyOffset(robot, dt, _E.get("OFFTAU", 0.01))
        self._offset = np.zeros(2)  # of the last tick's setpoint motion
        self._shares: dict[str, float] = {}
        self._low = model.actuator_ctrlrange[:, 0].copy()
        self._high = model.actuator_ctrlrange[:, 1].copy()
        # The servos' torque of the step just taken (MuJoCo's actuator force, updated in
        # place by mj_step2): what the judge compares with the motor limits.
        self._tau = data.actuator_force
        self._data = data
        self.com: ComReference | None = None
        self.force_difference = ForceDifference()
        self.ankle = AnkleAdmittance()
        self._cop_asked = np.zeros(2)
        from biped_dcm.robot.reference_dynamics import AnkleTorques
        self.ankle_torque = AnkleTorques(robot, omega)
        self._ankles = {side: np.array([i for i, n in enumerate(names) if n.startswith(side) and "ankle" in n]) for side in ("left", "right")}
        self._ankle_joint_idx = {side: [robot.joint_names.index(names[i]) for i in self._ankles[side]] for side in ("left", "right")}
        self._ss = None
        self._search = {"left": 0.0, "right": 0.0}
        self._pending = {}
        from biped_dcm.robot.reference_dynamics import KinematicCom
        self.kin_com = KinematicCom(robot)
        self._fb_reset = True
        self._fb_com = None
        self._walking = False
        self._obs = None
        self._landed = phase.landed
        self._polygon_of = phase.polygon_of
        self._polygon_key: tuple | None = None
        self._polygon_cache: SupportPolygon | None = None

    def targets(
        self, tgt: TickTargets, est: Estimate, stance: tuple[str, ...], zmp: np.ndarray
    ) -> TickTargets:
        """The stabilised targets of the tick (module doc), from the estimate only."""
        dt = self.dt
        if self.com is None:
            self.com = ComReference(self.omega, COM_ADMITTANCE, est.com, est.com_vel)
        rot_1, pos_1 = tgt.stance_pose
        rot_2, pos_2 = tgt.swing_pose
        # The CoP asked of the feet: the commanded ZMP plus the multibody offset, kept
        # inside the support polygon; the COM reference's LIP ZMP is that CoP minus the
        # offset (the CoP the feet can realise decides how the COM may accelerate).
        if MODE == 1.0:
            cop = np.asarray(zmp, dtype=float)[:2].copy()
        else:
            cop = np.asarray(zmp, dtype=float)[:2] + self._offset
        cop = self._polygon(stance).clamp(cop, COP_MARGIN).zmp
        self._cop_asked[:] = cop
        if MODE == 3.0:
            return self._targets3(tgt, est, stance, cop)
        if MODE == 2.0 and len(stance) == 1:
            com = tgt.com
            self._reset_com = True
            self._ss = (stance[0], cop.copy(), est)
        else:
            if MODE == 2.0 and getattr(self, "_reset_com", False):
                self.com = ComReference(self.omega, COM_ADMITTANCE, est.com, est.com_vel)
                self._reset_com = False
            self._ss = None
            com_xy = self.com.update(cop - self._offset, est.cop - self._offset, dt)
            com_xy = com_xy + COM_FEEDBACK * (com_xy - est.com[:2])
            com = np.array([com_xy[0], com_xy[1], tgt.com[2]])
        if len(stance) == 2:
            left_is_1 = tgt.stance == "left"
            left, right = (pos_1, pos_2) if left_is_1 else (pos_2, pos_1)
            fz_left, fz_right = est.foot_fz.tolist()
            dz = self.force_difference.update(cop, left, right, fz_left, fz_right, dt)
            self.ankle.relax(dt)
            share_right = load_share(cop, left, right)
            self._shares = {"left": 1.0 - share_right, "right": share_right}
        else:
            dz = self.force_difference.relax(dt)
            self._shares = {stance[0]: 1.0}
            if MODE != 2.0:
                roll, pitch = self.ankle.update(cop, est.cop, dt).tolist()
                rot_1 = tilt(roll, pitch) @ rot_1
        half = 0.5 * dz if tgt.stance == "left" else -0.5 * dz  # on limb 1's sole
        pos_1 = pos_1 + np.array([0.0, 0.0, half])
        pos_2 = pos_2 + np.array([0.0, 0.0, -half])
        return TickTargets(tgt.stance, (rot_1, pos_1), com, (rot_2, pos_2), tgt.swing)

    def _targets3(self, tgt, est, stance, cop):
        dt = self.dt
        rot_1, pos_1 = tgt.stance_pose
        rot_2, pos_2 = tgt.swing_pose
        p_lip = cop - self._offset
        feet = {}
        est_com = est.com
        if OBS > 0.0:
            if self._obs is None:
                self._obs = ComObserver(self.omega, OBS, est.com, est.com_vel)
            oc = self._obs.update(p_lip, est.com, dt)
            est_com = np.array([oc[0], oc[1], est.com[2]])
        if len(stance) == 1:
            com = tgt.com if OBS <= 0.0 else np.array([est_com[0], est_com[1], tgt.com[2]])
            self._walking = True
            self._reset_com = True
            self._fb_reset = True
            feet[stance[0]] = (cop, 1.0)
            self._shares = {stance[0]: 1.0}
            if FD3:
                self.force_difference.relax(dt)
        else:
            if getattr(self, "_reset_com", False):
                if OBS > 0.0:
                    self.com = ComReference(self.omega, COM_ADMITTANCE, est_com, self._obs.lip.com_vel)
                else:
                    self.com = ComReference(self.omega, COM_ADMITTANCE, est.com, est.com_vel)
                self._reset_com = False
            com_xy = self.com.update(p_lip, est.cop - self._offset, dt)
            if FBTAU > 0.0:
                if getattr(self, "_fb_com", None) is None or self._fb_reset:
                    self._fb_com = est.com[:2].copy()
                self._fb_com += (1.0 - math.exp(-dt / FBTAU)) * (est.com[:2] - self._fb_com)
                self._fb_reset = False
                com_xy = com_xy + COM_FEEDBACK * (com_xy - self._fb_com)
            elif KINCOM:
                anchor = "left" if est.foot_fz[0] >= est.foot_fz[1] else "right"
                lp = self._landed[anchor]
                ck = self.kin_com.com(est.q, anchor, lp.rotation, lp.translation)
                com_xy = com_xy + COM_FEEDBACK * (com_xy - ck[:2])
            else:
                fb = COM_FEEDBACK if (self._walking or WSFB) else 0.0
                com_xy = com_xy + fb * (com_xy - est_com[:2])
            com = np.array([com_xy[0], com_xy[1], tgt.com[2]])
            left_is_1 = tgt.stance == "left"
            left, right = (pos_1, pos_2) if left_is_1 else (pos_2, pos_1)
            s = load_share(cop, left, right)
            seg = left[:2] + s * (right[:2] - left[:2])
            d = cop - seg
            hx, hy = self.sole_half
            for side, c, sh in (("left", left, 1.0 - s), ("right", right, s)):
                pc = np.clip(c[:2] + d, c[:2] - np.array([hx, hy]) + FOOT_MARGIN, c[:2] + np.array([hx, hy]) - FOOT_MARGIN)
                feet[side] = (pc, sh)
            self._shares = {"left": 1.0 - s, "right": s}
            if FD3:
                fz_left, fz_right = est.foot_fz.tolist()
                dz = self.force_difference.update(cop, left, right, fz_left, fz_right, dt)
                half = 0.5 * dz if tgt.stance == "left" else -0.5 * dz
                pos_1 = pos_1 + np.array([0.0, 0.0, half])
                pos_2 = pos_2 + np.array([0.0, 0.0, -half])
        # Landing by force: a descending swing sole is aimed below the ground near its
        # end; a stance sole that carries nothing is lowered until it does.
        if tgt.swing is not None:
            self._search[tgt.swing.side] = 0.0
            if tgt.swing.velocity[2] < 0.0 and pos_2[2] < LAND_ZONE:
                pos_2 = pos_2 - np.array([0.0, 0.0, LAND_DEPTH * (1.0 - pos_2[2] / LAND_ZONE)])
        for side in stance:
            i = 0 if side == "left" else 1
            if self._pending.get(side, False):
                if est.foot_fz[i] < 30.0:
                    self._search[side] = min(self._search[side] + LAND_SPEED * dt, LAND_MAX)
                else:
                    self._pending[side] = False
        for side in ("left", "right"):
            if side not in stance:
                self._pending[side] = True
        limb1 = tgt.stance
        pos_1 = pos_1 - np.array([0.0, 0.0, self._search[limb1]])
        if len(stance) == 2:
            pos_2 = pos_2 - np.array([0.0, 0.0, self._search[stance[0] if stance[0] != limb1 else stance[1]]])
        fxy = self.ankle_torque.mass * self.omega**2 * (est.com[:2] - p_lip)
        self._feet = {side: (pc, np.array([sh * fxy[0], sh * fxy[1], (sh * self.ankle_torque.mass * 9.81) if FZMODE == 0 else est.foot_fz[0 if side == "left" else 1]])) for side, (pc, sh) in feet.items()}
        self._est = est
        return TickTargets(tgt.stance, (rot_1, pos_1), com, (rot_2, pos_2), tgt.swing)

    def _lip_p(self, cop):
        return cop - self._offset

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
        """The joint setpoint [rad] with the feed-forward (module doc) to the servos, inside
        their ctrlrange; the CoP asked of the feet as :attr:`JointCommand.cop`."""
        tau = self.static.torques(q_ref, self._shares)[self._order]
        ff = tau + self._kv * v_ref[self._pin_v]
        ctrl = q_ref[self._pin_q] + ff / self._kp
        if MODE == 3.0:
            e = self._est
            for side, (pc, f) in self._feet.items():
                idx = self._ankles[side]
                tau_a = self.ankle_torque.torques_f(e.q, side, pc, f)
                ctrl[idx] = e.q[self._pin_q[idx]] + LAT * e.v[self._pin_v[idx]] + (tau_a + self._kv[idx] * e.v[self._pin_v[idx]]) / self._kp[idx]
        if MODE == 2.0 and getattr(self, "_ss", None) is not None:
            side, cop, e = self._ss
            idx = self._ankles[side]
            tau_a = self.ankle_torque.torques(e.q, side, cop, e.com, self._lip_p(cop))
            ctrl[idx] = e.q[self._pin_q[idx]] + (tau_a + self._kv[idx] * e.v[self._pin_v[idx]]) / self._kp[idx]
        ctrl = np.clip(ctrl, self._low, self._high)
        if not math.isfinite(float(ctrl.sum())):
            raise FloatingPointError("the joint setpoint is not finite")
        self._offset = np.clip(self.offset.update(q_ref, v_ref), -OFFSET_MAX, OFFSET_MAX)
        if OFFDS == 0.0 and len(stance) == 2:
            self._offset[:] = 0.0
        return JointCommand(ctrl, self._tau, self._cop_asked.copy())
