"""Whole-body inverse dynamics: joint setpoints -> torques that put the CoP at the command.

One small QP a tick (proxsuite, from the Pinocchio team), with the generalized
acceleration ``dv`` (18,) and one 3D force per sole corner as unknowns:

    min  || dv - dv_des ||^2_W  +  w_c || J_s dv + dJ_s v + k_c J_s v ||^2  +  w_f || f ||^2
    s.t. M_b dv + h_b = (J_c^T f)_b                 floating-base dynamics (6 rows)
         sum_i f_z,i (p_i - p_cmd) = 0              the CoP is the commanded ZMP (2 rows)
         |f_x,i|, |f_y,i| <= mu/sqrt(2) f_z,i,  f_z,i >= 0    friction pyramid, unilateral

The stance soles' "do not move" is a heavily weighted cost (w_c), not an equality: at a
touch-down the landing foot still rocks, and a hard zero-acceleration constraint
together with the hard CoP and friction limits can be infeasible; weighted, the QP is
feasible whenever the commanded CoP is inside the stance polygon.

with ``dv_des = a_ref + Kp (q_ref - q) + Kd (v_ref - v)`` the joint-space task of the IK
setpoints (the base too: the IK solved for it). The joint torques follow from the
actuated rows, ``tau = M_j dv + h_j - (J_c^T f)_j``, plus the joint damping MuJoCo
applies, so that MuJoCo's motors reproduce the QP's motion.

Because the CoP is a hard equality and the contact forces are unilateral and inside
friction cones, the ZMP the feet are asked for is always one they can realise: the
command must already lie inside the support polygon (the loop clamps it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from proxsuite import proxqp

from biped_dcm.errors import BipedDCMError
from biped_dcm.robot.model import RobotModel
from biped_dcm.support import SupportPolygon

FORCE_SCALE = 100.0  # [N] unit of the force unknowns inside the QP


@dataclass(frozen=True)
class WbcGains:
    """Gains and weights of the whole-body QP.

    Attributes:
        kp: joint-space stiffness of the posture task [1/s^2].
        kd: joint-space damping of the posture task [1/s].
        base_weight: weight of the 6 floating-base rows of the posture task.
        joint_weight: weight of the 12 joint rows.
        force_weight: regularisation of the corner forces [1/N^2].
        contact_weight: w_c, weight of the stance soles' zero-acceleration task.
        contact_damping: k_c, sole velocity feedback in that task [1/s].
        trunk_weight: weight of the trunk-upright task (world frame).
        swing_weight: weight of the swing-sole task (world frame).
        swing_joint_weight: posture weight of the swing leg's joints while it swings.
        task_kp, task_kd: PD gains of those two tasks [1/s^2], [1/s].
        friction: Coulomb coefficient used in the pyramid (below MuJoCo's 1.0).
    """

    kp: float = 400.0
    kd: float = 40.0
    base_weight: float = 1.0
    joint_weight: float = 1.0
    force_weight: float = 1e-5
    contact_weight: float = 1e3
    trunk_weight: float = 10.0
    swing_weight: float = 100.0
    swing_joint_weight: float = 0.1
    task_kp: float = 400.0
    task_kd: float = 40.0
    contact_damping: float = 20.0
    friction: float = 0.7


@dataclass(frozen=True)
class SwingTask:
    """The swing sole's reference in the world frame: ``side``, position, velocity,
    acceleration (3,) [m, m/s, m/s^2]; its orientation reference is level."""

    side: str
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass
class WbcSolution:
    """One QP solve.

    Attributes:
        tau: joint torques (12,) [N m] in MuJoCo actuator order.
        dv: generalized acceleration (18,) (Pinocchio order).
        cop: CoP of the solved forces (2,) [m]: the ZMP sent to the feet (the command
            plus the multibody offset when ``lip_exact``).
        forces: corner forces (k, 3) [N], world frame.
    """

    tau: np.ndarray
    dv: np.ndarray
    cop: np.ndarray
    forces: np.ndarray


class WbcError(BipedDCMError):
    """The whole-body QP had no solution (a solver failure of the run)."""


class WholeBodyController:
    """The QP above for a given robot and sole size.

    Args:
        robot: the Pinocchio model and its maps.
        sole_half_size: (half length, half width) of a sole [m].
        gains: :class:`WbcGains`.
    """

    def __init__(
        self,
        robot: RobotModel,
        sole_half_size: tuple[float, float],
        gains: WbcGains | None = None,
        lip_exact: bool = True,
        dt: float = 1e-3,
        ldot_filter: float = 0.01,
    ) -> None:
        self.robot = robot
        self.lip_exact = lip_exact
        self._alpha = dt / (ldot_filter + dt)
        self._ldot = np.zeros(3)
        self._weight = robot.total_mass * 9.81
        self._fz = self._weight
        self.model = robot.pin_model
        self.data = self.model.createData()
        self.gains = gains or WbcGains()
        hx, hy = sole_half_size
        self.corners_in_sole = np.array(
            [[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]]
        )
        self.nv = self.model.nv
        self._qps: dict[int, proxqp.dense.QP] = {}  # one per number of stance feet
        self._damping = np.asarray(self.model.damping)[6:].copy()
        w = np.full(self.nv, self.gains.joint_weight)
        w[:6] = self.gains.base_weight
        self._w = w
        self._leg_v = {
            side: np.array([self.model.joints[self.model.getJointId(j)].idx_v for j in names])
            for side, names in robot.LEG_JOINTS.items()
        }
        self._mj_order = np.argsort(robot.pin_idx_v - 6)  # identity for this model
        self._mj_from_pin = robot.pin_idx_v - 6

    @staticmethod
    def _add_task(
        H: np.ndarray, gvec: np.ndarray, J: np.ndarray, target: np.ndarray, weight: float
    ) -> None:
        """Add w || J dv - target ||^2 to the cost (dv = the first J.shape[1] unknowns)."""
        nv = J.shape[1]
        H[:nv, :nv] += weight * (J.T @ J)
        gvec[:nv] -= weight * (J.T @ target)

    def _qp(self, n_feet: int) -> proxqp.dense.QP:
        if n_feet not in self._qps:
            nf = 12 * n_feet
            n = self.nv + nf
            n_eq = 6 + 2
            n_in = 4 * 4 * n_feet  # 4 friction rows per corner; f_z >= 0 via box
            qp = proxqp.dense.QP(n, n_eq, n_in, True)
            _configure(qp)
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._qps[n_feet] = qp
        return self._qps[n_feet]

    def solve(
        self,
        q: np.ndarray,
        v: np.ndarray,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
        stance: tuple[str, ...],
        cop: np.ndarray,
        swing: SwingTask | None = None,
    ) -> WbcSolution:
        """Torques for one tick.

        Args:
            q, v: measured configuration (19,) and velocity (18,) (Pinocchio order).
            q_ref, v_ref, a_ref: the IK setpoint and its derivatives.
            stance: the sides whose soles are on the ground (``("left",)``, both...).
            cop: the commanded ZMP (2,) [m], inside the stance support polygon.
            swing: the swing sole's world-frame reference, tracked as a task of its own
                (joint-space tracking alone lets the sole drift with the trunk).

        Raises:
            WbcError: the QP is infeasible.
        """
        model, data, g = self.model, self.data, self.gains
        nv = self.nv
        n_feet = len(stance)
        nf = 12 * n_feet
        n = nv + nf

        pin.computeAllTerms(model, data, q, v)  # M, nle, joint Jacobians, frames
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        pin.updateFramePlacements(model, data)
        M = data.M
        h = data.nle

        e = pin.difference(model, q, q_ref)
        dv_des = a_ref + g.kp * e + g.kd * (v_ref - v)

        H = np.zeros((n, n))
        gvec = np.zeros(n)
        w = self._w
        if swing is not None:
            # The swing leg follows its world-frame task; its joint-space setpoint only
            # regularises (it is off whenever the trunk is not exactly upright).
            w = w.copy()
            w[self._leg_v[swing.side]] = g.swing_joint_weight
        H[:nv, :nv] = np.diag(w)
        gvec[:nv] = -w * dv_des
        # Forces enter the QP in units of FORCE_SCALE so that their columns have the
        # magnitude of the accelerations' (the problem is better conditioned).
        H[nv:, nv:] = g.force_weight * FORCE_SCALE**2 * np.eye(nf)

        # Trunk upright (world frame): w_t || J_w dv - (-Kp log R - Kd w) ||^2.
        base = data.oMi[1]
        J_base = pin.getJointJacobian(model, data, 1, pin.LOCAL_WORLD_ALIGNED)[3:]
        omega = base.rotation @ v[3:6]
        a_trunk = -g.task_kp * pin.log3(base.rotation) - g.task_kd * omega
        self._add_task(H, gvec, J_base, a_trunk, g.trunk_weight)
        if swing is not None:
            fid = self.robot.sole_frame_ids[swing.side]
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            dJv = pin.getFrameClassicalAcceleration(
                model, data, fid, pin.LOCAL_WORLD_ALIGNED
            ).vector
            oMf = data.oMf[fid]
            vel = J @ v
            a_lin = (
                swing.acceleration
                + g.task_kp * (swing.position - oMf.translation)
                + g.task_kd * (swing.velocity - vel[:3])
            )
            a_ang = -g.task_kp * pin.log3(oMf.rotation) - g.task_kd * vel[3:]
            self._add_task(H, gvec, J, np.concatenate([a_lin, a_ang]) - dJv, g.swing_weight)

        A = np.zeros((8, n))
        b = np.zeros(8)
        C = np.zeros((16 * n_feet, n))
        JcT = np.zeros((nv, nf))
        corners_world = []
        row = 6  # the two CoP rows follow the 6 dynamics rows
        for k, side in enumerate(stance):
            fid = self.robot.sole_frame_ids[side]
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            dJv = pin.getFrameClassicalAcceleration(
                model, data, fid, pin.LOCAL_WORLD_ALIGNED
            ).vector
            self._add_task(H, gvec, J, -dJv - g.contact_damping * (J @ v), g.contact_weight)
            oMf = data.oMf[fid]
            for c in range(4):
                r_world = oMf.rotation @ self.corners_in_sole[c]
                p = oMf.translation + r_world
                corners_world.append(p)
                col = 12 * k + 3 * c
                # Generalized force of a point force: J_v^T f + J_w^T (r x f).
                JcT[:, col : col + 3] = J[:3].T + J[3:].T @ pin.skew(r_world)
        A[:6, :nv] = M[:6]
        A[:6, nv:] = -FORCE_SCALE * JcT[:6]
        b[:6] = -h[:6]
        corners_world = np.array(corners_world)
        # The CoP equality needs the command inside the stance corners' hull; the loop
        # clamps it to the landed soles, which can differ from the rocking soles by a
        # hair: project it onto this tick's corners so the QP stays feasible.
        if self.lip_exact:
            # Multibody offset: with the centroidal angular momentum changing at dL/dt,
            # the COM obeys the LIP with ZMP p only if the feet's CoP is at
            # p + (e_z x dL/dt) / F_z (SPEC section 9). dL/dt is that of the previous
            # tick's solution, low-pass filtered (time constant ldot_filter).
            cop = cop + np.array([-self._ldot[1], self._ldot[0]]) / self._fz
        polygon = SupportPolygon(corners_world[:, :2])
        cop = polygon.clamp(cop, 1e-3).zmp
        # CoP equality: sum_i f_z,i (x_i - p_x) = 0, same in y.
        for i, p in enumerate(corners_world):
            A[row, nv + 3 * i + 2] = FORCE_SCALE * (p[0] - cop[0])
            A[row + 1, nv + 3 * i + 2] = FORCE_SCALE * (p[1] - cop[1])
        mu = g.friction / np.sqrt(2.0)
        for i in range(4 * n_feet):
            fx, fy, fz = nv + 3 * i, nv + 3 * i + 1, nv + 3 * i + 2
            r = 4 * i
            C[r, fx], C[r, fz] = 1.0, -mu
            C[r + 1, fx], C[r + 1, fz] = -1.0, -mu
            C[r + 2, fy], C[r + 2, fz] = 1.0, -mu
            C[r + 3, fy], C[r + 3, fz] = -1.0, -mu
        lo = np.full(C.shape[0], -1e20)
        up = np.zeros(C.shape[0])
        lbox = np.full(n, -1e20)
        ubox = np.full(n, 1e20)
        lbox[nv + 2 :: 3] = 0.0

        fresh = n_feet not in self._qps
        qp = self._qp(n_feet)
        if fresh:
            qp.init(H, gvec, A, b, C, lo, up, lbox, ubox)
        else:
            qp.update(H, gvec, A, b, C, lo, up, lbox, ubox)
        qp.solve()
        res = qp.results
        if res.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            # A warm start from a very different contact state can mislead the solver's
            # infeasibility detection: retry once from scratch before giving up.
            qp = proxqp.dense.QP(n, A.shape[0], C.shape[0], True)
            _configure(qp)
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(H, gvec, A, b, C, lo, up, lbox, ubox)
            qp.solve()
            self._qps[n_feet] = qp
            res = qp.results
            self.last_problem = (H, gvec, A, b, C, lo, up, lbox, ubox)
        if res.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            raise WbcError(f"whole-body QP not solved ({res.info.status}) with stance {stance}")
        x = res.x
        dv = x[:nv]
        f = FORCE_SCALE * x[nv:]
        if self.lip_exact:
            pin.computeCentroidalMapTimeVariation(model, data, q, v)
            ldot = data.Ag[3:] @ dv + data.dAg[3:] @ v
            self._ldot += self._alpha * (ldot - self._ldot)
            self._fz = max(float(f[2::3].sum()), 0.5 * self._weight)
        tau_pin = M[6:] @ dv + h[6:] - JcT[6:] @ f + self._damping * v[6:]
        fz = f[2::3]
        total = fz.sum()
        achieved = (fz @ corners_world[:, :2]) / total if total > 1e-9 else np.full(2, np.nan)
        return WbcSolution(
            tau=tau_pin[self._mj_from_pin],
            dv=dv.copy(),
            cop=achieved,
            forces=f.reshape(-1, 3).copy(),
        )


def _configure(qp: proxqp.dense.QP) -> None:
    """Solver settings. The problem is always feasible (zero forces satisfy every
    constraint), so infeasibility detection only produces false alarms on this
    ill-conditioned problem (contact weight 1e3 against force weight 1e-5): its
    thresholds are set far below the solution accuracy."""
    qp.settings.eps_abs = 1e-6
    qp.settings.eps_rel = 0.0
    qp.settings.eps_primal_inf = 1e-12
    qp.settings.eps_dual_inf = 1e-12
    qp.settings.max_iter = 1000
    qp.settings.verbose = False
