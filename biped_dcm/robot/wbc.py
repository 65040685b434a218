"""Whole-body inverse dynamics: joint setpoints -> torques that put the CoP at the command.

One small QP a tick, with the generalized acceleration ``dv`` (18,) and one 3D force
per sole corner as unknowns:

    min  || dv - dv_des ||^2_W  +  w_c || J_s dv + dJ_s v + k_c J_s v ||^2  +  w_f || f ||^2
    s.t. M_b dv + h_b = (J_c^T f)_b                 floating-base dynamics (6 rows)
         sum_i f_z,i (p_i - p_cmd) = 0              the CoP is the commanded ZMP (2 rows)
         |f_x,i|, |f_y,i| <= mu/sqrt(2) f_z,i      friction pyramid (hence f_z,i >= 0)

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

Solving it: on last tick's active friction constraints, exactly, by one KKT system
whose solution is accepted only if it is the optimum
(:mod:`biped_dcm.robot.active_set`; ~98 % of the ticks of a walk); otherwise by
proxsuite (from the Pinocchio team), warm-started from last tick's solution. The
matrices are preallocated per contact state, their constant parts filled once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from proxsuite import proxqp

from biped_dcm.errors import BipedDCMError
from biped_dcm.robot.active_set import ActiveSetQp
from biped_dcm.robot.model import RobotModel
from biped_dcm.support import SupportPolygon

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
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
        self._ws: dict[int, _Workspace] = {}  # one per number of stance feet
        self._damping = np.asarray(self.model.damping)[6:].copy()
        w = np.full(self.nv, self.gains.joint_weight)
        w[:6] = self.gains.base_weight
        self._w = w
        self._diag_w = np.diag(w)
        self._leg_v = {
            side: np.array([self.model.joints[self.model.getJointId(j)].idx_v for j in names])
            for side, names in robot.LEG_JOINTS.items()
        }
        self._w_swing = {}
        for side, cols in self._leg_v.items():
            ws = w.copy()
            ws[cols] = self.gains.swing_joint_weight
            self._w_swing[side] = (ws, np.diag(ws))
        self._mj_order = np.argsort(robot.pin_idx_v - 6)  # identity for this model
        self._mj_from_pin = robot.pin_idx_v - 6

    def _workspace(self, n_feet: int, swing: bool) -> _Workspace:
        key = (n_feet, swing)
        ws = self._ws.get(key)
        if ws is None:
            ws = _Workspace(self.nv, n_feet, swing, self.gains)
            self._ws[key] = ws
        return ws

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
        ws = self._workspace(len(stance), swing is not None)
        A, b, Hd, gd = ws.A, ws.b, ws.Hd, ws.gd  # Hd, gd: views into ws.H, ws.g
        J_task, t_task = ws.J_task, ws.t_task

        # One Pinocchio pass: M, nle, joint Jacobians, and the joint accelerations at
        # dv = 0 (what getFrameClassicalAcceleration reads: the dJ v terms below).
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        M = data.M
        h = data.nle

        # Joint-space task: w || dv - dv_des ||^2 (H block diag(w), gradient -w dv_des).
        e = pin.difference(model, q, q_ref)
        dv_des = a_ref + g.kp * e + g.kd * (v_ref - v)
        if swing is None:
            w, diag_w = self._w, self._diag_w
        else:
            # The swing leg follows its world-frame task; its joint-space setpoint only
            # regularises (it is off whenever the trunk is not exactly upright).
            w, diag_w = self._w_swing[swing.side]
        np.multiply(w, dv_des, out=gd)
        np.negative(gd, out=gd)

        # World-frame tasks w_i || J_i dv - target_i ||^2, stacked (ws.J_task rows):
        # trunk upright, J_w dv -> -Kp log R - Kd w; the swing sole on its reference;
        # the stance soles still, J dv + dJ v + k_c J v -> 0.
        R_base = data.oMi[1].rotation
        J_task[0:3] = pin.getJointJacobian(model, data, 1, _LWA)[3:]
        t_task[0:3] = -g.task_kp * pin.log3(R_base) - g.task_kd * (R_base @ v[3:6])
        row = 3
        if swing is not None:
            fid = self.robot.sole_frame_ids[swing.side]
            J = J_task[3:9]
            J[:] = pin.getFrameJacobian(model, data, fid, _LWA)
            oMf = data.oMf[fid]
            vel = J @ v
            target = t_task[3:9]
            target[:3] = (
                swing.acceleration
                + g.task_kp * (swing.position - oMf.translation)
                + g.task_kd * (swing.velocity - vel[:3])
            )
            target[3:] = -g.task_kp * pin.log3(oMf.rotation) - g.task_kd * vel[3:]
            target -= pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
            row = 9
        JcT, corners, G = ws.JcT, ws.corners, ws.G
        for k, side in enumerate(stance):
            fid = self.robot.sole_frame_ids[side]
            J = J_task[row : row + 6]
            J[:] = pin.getFrameJacobian(model, data, fid, _LWA)
            target = t_task[row : row + 6]
            np.multiply(J @ v, -g.contact_damping, out=target)
            target -= pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
            row += 6
            oMf = data.oMf[fid]
            r_world = self.corners_in_sole @ oMf.rotation.T  # (4, 3) corner offsets
            np.add(oMf.translation, r_world, out=corners[4 * k : 4 * k + 4])
            # Generalized force of a point force f at r: J_v^T f + J_w^T (r x f), i.e.
            # J^T [I; [r]x] for the corner's three columns (ws.G, linear in r).
            np.matmul(r_world.reshape(1, 12), ws.skew_map, out=ws.G_skew)
            np.matmul(J.T, G, out=JcT[:, 12 * k : 12 * k + 12])
        Js = ws.J_scaled
        np.multiply(J_task, ws.sqrt_w, out=Js)
        np.add(diag_w, Js.T @ Js, out=Hd)
        gd -= Js.T @ (ws.sqrt_w[:, 0] * t_task)

        # Floating-base dynamics M_b dv + h_b = (J_c^T f)_b, forces in FORCE_SCALE units.
        A[:6, :nv] = M[:6]
        np.multiply(JcT[:6], -FORCE_SCALE, out=A[:6, nv:])
        np.negative(h[:6], out=b[:6])
        cx, cy = float(cop[0]), float(cop[1])
        if self.lip_exact:
            # Multibody offset: with the centroidal angular momentum changing at dL/dt,
            # the COM obeys the LIP with ZMP p only if the feet's CoP is at
            # p + (e_z x dL/dt) / F_z (SPEC section 9). dL/dt is that of the previous
            # tick's solution, low-pass filtered (time constant ldot_filter).
            cx, cy = cx + -self._ldot[1] / self._fz, cy + self._ldot[0] / self._fz
        # The CoP equality needs the command inside the stance corners' hull; the loop
        # clamps it to the landed soles, which can differ from the rocking soles by a
        # hair: project it onto this tick's corners so the QP stays feasible.
        cx, cy = ws.hull.clamp(corners[:, :2], (cx, cy), 1e-3)
        # CoP equality: sum_i f_z,i (x_i - p_x) = 0, same in y.
        np.multiply(corners[:, 0] - cx, FORCE_SCALE, out=A[6, nv + 2 :: 3])
        np.multiply(corners[:, 1] - cy, FORCE_SCALE, out=A[7, nv + 2 :: 3])

        # The QP: exactly, on last tick's active friction constraints when they are still
        # the optimum's (almost every tick), else proxsuite, warm-started from last tick.
        out = ws.active.solve(Hd, gd, A, b)
        if out is None:
            out = self._proxsuite(ws, stance)
            ws.active.learn(out[0])
            # Re-solve exactly on the active set proxsuite found: the result then depends
            # only on that (discrete) set, not on proxsuite's last bits, which vary from
            # run to run with memory layout: runs become reproducible.
            exact = ws.active.solve(Hd, gd, A, b)
            if exact is not None:
                out = exact
        ws.last = out
        x = out[0]
        dv = x[:nv].copy()
        f = FORCE_SCALE * x[nv:]
        fz = f[2::3]
        total = float(fz.sum())
        tau_pin = M[6:] @ dv + h[6:] - JcT[6:] @ f + self._damping * v[6:]
        if self.lip_exact:
            # dL/dt = (A_g dv + dA_g v)_angular of this solution (overwrites data's
            # kinematics, not needed any more this tick).
            pin.computeCentroidalMomentumTimeVariation(model, data, q, v, dv)
            ldot = data.dhg.angular
            self._ldot += self._alpha * (ldot - self._ldot)
            self._fz = max(total, 0.5 * self._weight)
        achieved = (fz @ corners[:, :2]) / total if total > 1e-9 else np.full(2, np.nan)
        return WbcSolution(
            tau=tau_pin[self._mj_from_pin],
            dv=dv,
            cop=achieved,
            forces=f.reshape(-1, 3),
        )

    def _proxsuite(self, ws: _Workspace, stance) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The QP by proxsuite: ``(x, y, z)``; raises WbcError if it is not solved."""
        H, gvec, A, b = ws.H, ws.g, ws.A, ws.b
        qp = ws.qp
        if qp is None:
            qp = ws.qp = _new_qp(ws, proxqp.InitialGuess.WARM_START)
            qp.init(H, gvec, A, b, ws.C, ws.lo, ws.up)
        else:
            # C and the bounds are constant: only the cost and the equalities change.
            qp.update(H=H, g=gvec, A=A, b=b)
        qp.solve(*ws.last)
        res = qp.results
        if res.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            # A warm start from a very different contact state can mislead the solver's
            # infeasibility detection: retry once from scratch before giving up.
            qp = ws.qp = _new_qp(ws, proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
            qp.init(H, gvec, A, b, ws.C, ws.lo, ws.up)
            qp.solve()
            res = qp.results
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
        if res.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            raise WbcError(f"whole-body QP not solved ({res.info.status}) with stance {stance}")
        return res.x.copy(), res.y.copy(), res.z.copy()


class _Workspace:
    """Preallocated QP data for one contact state (the constant parts filled once).

    Unknowns ``x = [dv (nv,), f / FORCE_SCALE (12 k,)]``: forces enter in units of
    FORCE_SCALE so that their columns have the magnitude of the accelerations' (the
    problem is better conditioned).
    """

    def __init__(self, nv: int, n_feet: int, swing: bool, gains: WbcGains) -> None:
        nf = 12 * n_feet
        n = nv + nf
        self.n = n
        self.H = np.zeros((n, n))
        self.H[nv:, nv:] = gains.force_weight * FORCE_SCALE**2 * np.eye(nf)
        self.Hd = self.H[:nv, :nv]
        self.g = np.zeros(n)
        self.gd = self.g[:nv]
        self.A = np.zeros((8, n))  # 6 floating-base dynamics rows, 2 CoP rows
        self.b = np.zeros(8)
        # The stacked world-frame tasks: trunk (3 rows), swing sole (6), stance soles (6).
        weights = [gains.trunk_weight] * 3
        if swing:
            weights += [gains.swing_weight] * 6
        weights += [gains.contact_weight] * 6 * n_feet
        self.sqrt_w = np.sqrt(np.array(weights))[:, None]
        self.J_task = np.zeros((len(weights), nv))
        self.J_scaled = np.zeros((len(weights), nv))
        self.t_task = np.zeros(len(weights))
        # G = [I I I I; [r_1]x ... [r_4]x] (6, 12): the bottom half is linear in the
        # corner offsets, G_skew (flat) = r (flat, 12) @ skew_map.
        self.G = np.zeros((6, 12))
        self.G[:3] = np.tile(np.eye(3), 4)
        self.G_skew = self.G[3:].reshape(1, 36)
        self.skew_map = np.zeros((12, 36))
        for c in range(4):
            for axis in range(3):
                r = np.zeros(3)
                r[axis] = 1.0
                block = np.zeros((3, 12))
                block[:, 3 * c : 3 * c + 3] = pin.skew(r)
                self.skew_map[3 * c + axis] = block.ravel()
        # Friction pyramid, 4 rows per corner: |f_x|, |f_y| <= mu/sqrt(2) f_z (which
        # implies f_z >= 0: no separate unilateral rows, nor proxsuite's box constraints,
        # which would span every unknown).
        n_corners = 4 * n_feet
        n_in = 4 * n_corners
        self.C = np.zeros((n_in, n))
        mu = gains.friction / np.sqrt(2.0)
        for i in range(n_corners):
            fx, fy, fz = nv + 3 * i, nv + 3 * i + 1, nv + 3 * i + 2
            r = 4 * i
            self.C[r, fx], self.C[r, fz] = 1.0, -mu
            self.C[r + 1, fx], self.C[r + 1, fz] = -1.0, -mu
            self.C[r + 2, fy], self.C[r + 2, fz] = 1.0, -mu
            self.C[r + 3, fy], self.C[r + 3, fz] = -1.0, -mu
        self.lo = np.full(n_in, -1e20)
        self.up = np.zeros(n_in)
        self.active = ActiveSetQp(nv, n_corners, mu, gains.force_weight * FORCE_SCALE**2)
        # Last solution and multipliers, proxsuite's warm start.
        self.last = (np.zeros(n), np.zeros(8), np.zeros(n_in))
        self.JcT = np.zeros((nv, nf))
        self.corners = np.zeros((n_corners, 3))
        self.hull = _CornerHull(4 * n_feet)
        self.qp: proxqp.dense.QP | None = None


def _new_qp(ws: _Workspace, initial_guess: proxqp.InitialGuess) -> proxqp.dense.QP:
    qp = proxqp.dense.QP(ws.n, ws.A.shape[0], ws.C.shape[0])
    _configure(qp)
    qp.settings.initial_guess = initial_guess
    return qp


class _CornerHull:
    """``SupportPolygon(points).clamp(p, margin).zmp`` for the sole corners, without
    rebuilding the polygon every tick.

    The corners move by micrometres from tick to tick, so last tick's hull vertices (their
    indices) still make a convex polygon inside this tick's hull; that is checked (every
    vertex inside every edge: convex, counter-clockwise), and the point is returned as is
    when it lies inside every edge moved in by the margin with room to spare. That
    polygon is inside the hull, so its shrunk copy is inside the hull's shrunk copy,
    where :class:`SupportPolygon` returns the point as is too. Any other case (another
    vertex set, a point near or beyond the shrunk edges) goes to :class:`SupportPolygon`
    itself, and its vertices are kept for the next tick.
    """

    _SLACK = 1e-7  # [m] room required for the fast path (a disc of area 3e-14 m^2)

    def __init__(self, n_points: int) -> None:
        self.n_points = n_points
        # Single sole: the corners (front-left, rear-left, rear-right, front-right) are CCW.
        self._set([0, 1, 2, 3] if n_points == 4 else None)

    def _set(self, idx: list[int] | None) -> None:
        if idx is None:
            self.edges = None
            return
        # Per polygon edge: its two ends and the other vertices (inside, if convex).
        nxt = idx[1:] + idx[:1]
        self.edges = [
            (i, j, [k for k in idx if k not in (i, j)]) for i, j in zip(idx, nxt, strict=True)
        ]

    def clamp(self, points: np.ndarray, p: np.ndarray, margin: float) -> np.ndarray:
        """Args: points ``(k, 2)`` [m], p ``(2,)`` [m], margin [m]; returns ``(2,)`` [m]."""
        if self.edges is not None:
            # Plain floats: for 4 to 8 points this is several times faster than numpy.
            pts = points.tolist()
            px, py = float(p[0]), float(p[1])
            limit = -(margin + self._SLACK)
            for i, j, others in self.edges:
                x0, y0 = pts[i]
                x1, y1 = pts[j]
                ex, ey = x1 - x0, y1 - y0
                length = math.hypot(ex, ey)
                nx, ny = ey / length, -ex / length  # outward unit normal
                c = nx * x0 + ny * y0
                if nx * px + ny * py - c > limit:
                    break
                if any(nx * pts[k][0] + ny * pts[k][1] - c > 1e-12 for k in others):
                    break
            else:
                return np.array((px, py))
        polygon = SupportPolygon(points)
        points_list = points.tolist()
        self._set([points_list.index(v) for v in polygon.vertices.tolist()])
        return polygon.clamp(p, margin).zmp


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
