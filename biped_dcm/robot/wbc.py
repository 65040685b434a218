"""Whole-body inverse dynamics: joint setpoints -> torques that put the CoP at the command.

One small QP a tick, with the generalized acceleration ``dv`` (18,) and one 3D force
per sole corner as unknowns:

    min  || dv - dv_des ||^2_W  +  w_c || J_s dv + dJ_s v + k_c J_s v ||^2  +  w_f || f ||^2
    s.t. M_b dv + h_b = (J_c^T f)_b                 floating-base dynamics (6 rows)
         sum_i f_z,i (p_i - p_cmd) = 0              the CoP is the commanded ZMP (2 rows)
         |f_x,i|, |f_y,i| <= mu_p f_z,i            friction pyramid (hence f_z,i >= 0)
         tau_min <= M_j dv + h_j - (J_c^T f)_j + d_j v_j <= tau_max     motor torques

The limits are the simulated model's (:mod:`biped_dcm.robot.limits`): ``tau_min``,
``tau_max`` the actuators' torque range, ``mu_p = s mu_sq`` with ``mu_sq`` the largest
square pyramid inside MuJoCo's friction cone of the sole-floor coefficient (``mu /
sqrt(2)`` for its elliptic cone) and ``s`` a safety factor (WbcGains.friction_safety,
0.7: MuJoCo's soft contacts creep before the Coulomb bound, and the QP's four corner
forces are not MuJoCo's contact points).

Only the model's own laws and limits are hard; every wish is a cost. The stance soles'
"do not move" is a heavily weighted cost (w_c), not an equality: at a touch-down the
landing foot still rocks, and a hard zero-acceleration constraint together with the hard
CoP and friction limits can be infeasible. So the QP is feasible whatever the state and
the limits: ``f = 0``, ``tau = 0`` and the ``dv`` of the full dynamics
``M dv + h = S^T tau`` (M is invertible) meet every constraint (the CoP rows are
homogeneous in f, and ``tau_min <= 0 <= tau_max`` is checked when the limits are read).
When the torque limits bind, the posture, trunk, swing and sole tasks give way, in the
proportion of their weights; the CoP, the friction pyramid and the torque range hold.

with ``dv_des = a_ref + Kp (q_ref - q) + Kd (v_ref - v)`` the joint-space task of the IK
setpoints (the base too: the IK solved for it). The joint torques follow from the
actuated rows, ``tau = M_j dv + h_j - (J_c^T f)_j``, plus the joint damping ``d_j v_j``
MuJoCo applies, so that MuJoCo's motors reproduce the QP's motion; these are the
torques the range constrains (what the motor delivers, damping included).

Because the CoP is a hard equality and the contact forces are unilateral and inside
friction cones, the ZMP the feet are asked for is always one they can realise: the
command must already lie inside the support polygon (the loop clamps it).

The CMP strategy (``[robot] cmp_strategy``, by default on with step adjustment only):
where the DCM controller wanted a ZMP outside the support polygon, the feet realise the
clamped one and the rest is asked of the body's angular momentum. On the LIP the COM
obeys the centroidal moment pivot, CMP = CoP + (dL_y, -dL_x) / F_z (L the centroidal
angular momentum), so with r the wanted ZMP less the clamped one the wanted rate is
dL/dt = F_z (-r_y, r_x, 0), capped in magnitude (:data:`CMP_LDOT_MAX`), F_z the robot's
weight. A task ``w_L || (A_g dv + dA_g v)_angular - dL_wanted ||^2`` (w_L =
:data:`CMP_WEIGHT`; while nothing is wanted it holds dL/dt = 0 at the lighter
:data:`CMP_IDLE_WEIGHT`) asks for it, and the multibody offset below then shifts the CoP
by the dL/dt not wanted: the filtered rate less the part of the wanted one it delivers
(its share along the wanted rate, between none and all of it), so that a rate the body
does not deliver is not asked of the CoP instead. The CoP still stays inside the support
polygon; only the CMP may leave it, by leaning or swinging the body, for as long as the
posture and trunk tasks let it.

Solving it (:mod:`biped_dcm.robot.qp_kernels`, compiled): the QP is assembled from the
Pinocchio quantities and solved by a dual active-set iteration (Goldfarb-Idnani, each
step a range-space KKT solve, :mod:`biped_dcm.robot.qp_active_set`) warm-started from
last tick's active friction and torque constraints: 0 steps when that set is still the
optimum's, a few when the contact changes. Only if the iteration fails (a bound on its
steps, or dependent rows) does quadprog solve the QP, whose active set is then learnt and
the iteration re-run from it (:attr:`WholeBodyController.misses` counts those ticks;
the fallback, the workspaces and the Pinocchio views the kernels read are in
:mod:`biped_dcm.robot.wbc_workspace`).
Every step is plain arithmetic in a fixed order (no BLAS, no solver whose last bits
depend on memory layout): the same run gives the same bits in every process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from biped_dcm.errors import InputError, WbcError  # WbcError: importable here too
from biped_dcm.robot import qp_kernels as kern
from biped_dcm.robot.layout import Buffer
from biped_dcm.robot.limits import JointLevelLimits, joint_level_limits
from biped_dcm.robot.model import SIDES, RobotModel, load_mujoco
from biped_dcm.robot.wbc_constants import WbcGains, fill_constants  # WbcGains: from here too
from biped_dcm.robot.wbc_workspace import (  # WbcSolution: importable from here too
    WbcSolution,
    Workspace,
    pinocchio_arrays,
    quadprog_fallback,
)

FORCE_SCALE = kern.FORCE_SCALE  # [N] unit of the force unknowns inside the QP
_warm = False  # the kernels are loaded (qp_kernels.warm_up) once per process
COP_MARGIN = 1e-3  # [m] the solved CoP keeps this far inside the stance corners' hull
#: The CMP strategy's task weight (on dL/dt in N m) and the largest angular momentum
#: rate it asks for [N m] (about what the trunk's righting after a 7 N s push gives).
CMP_WEIGHT = 10.0
CMP_LDOT_MAX = 30.0
#: The task's weight while no rate is wanted (dL/dt held at 0, a light damping of the
#: body's angular momentum): the full CMP_WEIGHT then fought the momentum a fast walk's
#: swing leg carries (docs/stepping.md, "The CMP strategy").
CMP_IDLE_WEIGHT = 3.0


@dataclass(frozen=True)
class SwingTask:
    """The swing sole's reference in the world frame: ``side``, position, velocity,
    acceleration (3,) [m, m/s, m/s^2]; its orientation reference is level. ``settled``:
    a swing re-aimed by step adjustment whose horizontal motion is done (the sole only
    comes down now): the QP then weighs the whole swing task as its height row
    (``swing_height_weight``), so that the hurried sole stops where it was sent instead
    of drifting on towards the stance foot."""

    side: str
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    settled: bool = False


@dataclass(frozen=True)
class WbcQp:
    """The QP of one solve, in its own units (forces / FORCE_SCALE), dense, for checks:
    ``min 1/2 x^T H x + g^T x  s.t.  A x = b,  C x <= 0,  d_lo <= D x <= d_hi``.

    Attributes:
        H: (n, n). g: (n,). A: (8, n). b: (8,). C: (4 k, n), the friction pyramids.
        D: (12, n), the motor torques less their bias (qp_kernels._torque_rows), in
            Pinocchio joint order. d_lo, d_hi: (12,) their range [N m] (+-inf: none).
        x: the solution the controller used (n,).
        states: the corner states it was found on (k,) (qp_kernels: -1 unloaded, else
            the bit mask of the active pyramid rows).
        torque_states: the torque rows' states (12,) (0 free, 1 at d_hi, -1 at d_lo).
        jacobians: (4, 6, nv) the LOCAL_WORLD_ALIGNED frame Jacobians it was built from
            (stance soles in slots 0-1, the swing sole in slot 2, the base joint in 3;
            unused slots as left by earlier solves).
        accelerations: (3, 6) the soles' classical accelerations, in the same slots.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    D: np.ndarray
    d_lo: np.ndarray
    d_hi: np.ndarray
    x: np.ndarray
    states: np.ndarray
    torque_states: np.ndarray
    jacobians: np.ndarray
    accelerations: np.ndarray


class WholeBodyController:
    """The QP above for a given robot and sole size.

    Args:
        robot: the Pinocchio model and its maps.
        sole_half_size: (half length, half width) of a sole [m].
        gains: :class:`WbcGains`.
        lip_exact: shift the CoP by the multibody offset (e_z x dL/dt) / F_z.
        dt: control period [s]: the dL/dt filter is discretised with it.
        ldot_filter: time constant of the dL/dt low-pass filter [s] (>= 0).
        limits: the torque range and friction the QP respects; by default those of the
            project's scene.xml as written (a simulator passes its running model's).

    Raises:
        ValueError: dt not positive, ldot_filter negative, friction_safety outside
            (0, 1], or limits not for 12 joints.
    """

    def __init__(
        self,
        robot: RobotModel,
        sole_half_size: tuple[float, float],
        gains: WbcGains | None = None,
        lip_exact: bool = True,
        dt: float = 1e-3,
        ldot_filter: float = 0.01,
        limits: JointLevelLimits | None = None,
    ) -> None:
        if not dt > 0.0:
            raise InputError(f"control period dt = {dt} s must be positive")
        if not ldot_filter >= 0.0:
            raise InputError(f"ldot_filter = {ldot_filter} s must be >= 0")
        self.robot = robot
        self.lip_exact = lip_exact
        #: The control period [s] and the dL/dt filter's time constant [s].
        self.dt, self.ldot_filter = dt, ldot_filter
        self.model = model = robot.pin_model
        # The kernels read views of this Data's arrays (pinocchio_arrays):
        # it lives as long as the controller and is never replaced.
        self.data = data = model.createData()
        self.gains = g = gains or WbcGains()
        hx, hy = sole_half_size
        self.corners_in_sole = np.array(
            [[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]]
        )
        self.nv = nv = model.nv
        if limits is None:
            limits = joint_level_limits(load_mujoco(scene=True)[0], robot)
        nj = nv - 6
        if limits.torque_min.shape != (nj,) or limits.torque_max.shape != (nj,):
            raise InputError(f"torque limits for {nj} joints expected, got {limits}")
        if not 0.0 < g.friction_safety <= 1.0:
            raise InputError(f"friction_safety = {g.friction_safety} must be in (0, 1]")
        self.limits = limits
        #: mu_p of the friction pyramid the QP uses.
        self.mu_pyramid = self._mu = g.friction_safety * limits.pyramid_friction
        self._h_force = g.force_weight * FORCE_SCALE**2
        #: The motor torque range (12,) [N m] in Pinocchio joint order (idx_v - 6).
        self.torque_min_pin = np.empty(nj)
        self.torque_max_pin = np.empty(nj)
        self.torque_min_pin[np.asarray(robot.pin_idx_v) - 6] = limits.torque_min
        self.torque_max_pin[np.asarray(robot.pin_idx_v) - 6] = limits.torque_max

        # Constants and the dL/dt filter's state, one record (qp_kernels.constants_layout).
        self._constants = Buffer(kern.constants_layout(nv))
        self._momentum_weight = g.momentum_weight  # while a rate is wanted (want_cmp)
        self._idle_weight = min(g.momentum_weight, CMP_IDLE_WEIGHT)  # while none is
        self._settled = False  # the swing task's weight is swing_weight's (solve)
        self._weight = robot.total_mass * 9.81
        fill_constants(
            self._constants.view, robot, g, self.torque_min_pin, self.torque_max_pin,
            self.corners_in_sole, mu=self._mu, h_force=self._h_force, cop_margin=COP_MARGIN,
            momentum_weight=self._idle_weight, dt=dt, ldot_filter=ldot_filter,
            lip_exact=lip_exact,
        )  # fmt: skip
        self._pin = pinocchio_arrays(model, data, robot.sole_frame_ids)
        self._R_base = data.oMi[1].rotation
        self._R_sole = [data.oMf[robot.sole_frame_ids[side]].rotation for side in SIDES]
        self._side = {side: k for k, side in enumerate(SIDES)}
        self._zero3 = np.zeros(3)
        global _warm
        if not _warm:
            kern.warm_up(nv)
            _warm = True
        # One workspace per layout, index 2 (n_feet - 1) + (a swing task).
        self._ws = [
            Workspace(nv, n_feet, self._mu, self._h_force) for n_feet in (1, 2) for _ in (0, 1)
        ]
        #: Ticks solved by the active-set iteration (``guessed``: on last tick's set,
        #: ``iterated``: after one or more steps; ``hits`` both) / by the fallback solver.
        self.guessed = 0
        self.iterated = 0
        self.hits = 0
        self.misses = 0
        #: Solves with at least one motor torque at a bound of its range.
        self.torque_limited = 0
        self._last: Workspace | None = None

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

        Returns:
            The solution, in arrays of the controller's that the next :meth:`solve` with
            the same number of stance feet and swing task (or none) overwrites: copy what
            must outlive it.

        Raises:
            WbcError: the QP is infeasible, or the stance corners span no polygon.
        """
        model, data = self.model, self.data
        n_feet = len(stance)
        if n_feet not in (1, 2):
            raise WbcError(f"the whole-body QP needs one or two stance feet, got {stance}")
        ws = self._last = self._ws[2 * n_feet - 2 + (swing is not None)]
        settled = swing is not None and swing.settled
        if settled != self._settled:  # a settled swing: the whole task at the height's weight
            self._settled = settled
            g = self.gains
            self._constants.view.swing_weight[...] = (
                g.swing_height_weight if settled else g.swing_weight
            )

        # One Pinocchio pass: M, nle, joint Jacobians, the joint accelerations at dv = 0
        # (what the soles' classical accelerations read: the dJ v terms), and the
        # centroidal map A_g and its rate dA_g (dL/dt = (A_g dv + dA_g v)_angular of the
        # solution, for the next tick's offset). The kernel reads them, and the frame
        # placements, in place (pinocchio_arrays).
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        e = pin.difference(model, q, q_ref)
        log_base = pin.log3(self._R_base)
        side = self._side
        s1 = side[stance[1]] if n_feet == 2 else -1
        if swing is None:
            sw = -1
            log_sw = p_sw_ref = v_sw_ref = a_sw_ref = self._zero3
        else:
            sw = side[swing.side]
            log_sw = pin.log3(self._R_sole[sw])
            p_sw_ref, v_sw_ref, a_sw_ref = swing.position, swing.velocity, swing.acceleration
        # The kernel shifts the command by the multibody offset when lip_exact: with the
        # centroidal angular momentum changing at dL/dt, the COM obeys the LIP with ZMP p
        # only if the feet's CoP is at p + (e_z x dL/dt) / F_z (docs/design.md#offset). dL/dt is
        # that of the previous tick's solution, low-pass filtered (time constant
        # ldot_filter), F_z its total vertical force (qp_kernels.update_ldot).
        status = kern.tick(
            self._constants.array, ws.record, *self._pin, e, v, v_ref, a_ref, cop, log_base,
            side[stance[0]], s1, sw, log_sw, p_sw_ref, v_sw_ref, a_sw_ref,
        )  # fmt: skip
        if status == kern.BAD_HULL:
            raise WbcError(
                f"the stance corners of {stance} span no support polygon: "
                f"{ws.corners[:, :2].tolist()}"
            )
        if status == kern.MISS:
            self.misses += 1
            quadprog_fallback(ws, self._mu, self._h_force, stance)
            pa = self._pin
            kern.finish(self._constants.array, ws.record, pa.M, pa.nle, pa.Ag, pa.dAg, v)
        else:
            self.hits += 1
            if self._constants.view.qp_steps == 0:
                self.guessed += 1
            else:
                self.iterated += 1
        if self._constants.view.at_limit > 0:
            self.torque_limited += 1
        return ws.solution

    def want_cmp(self, offset: np.ndarray | None) -> None:
        """The CMP strategy: ask the next solves for the angular momentum rate that puts
        the CMP ``offset`` (2,) [m] from the CoP (the wanted ZMP less the clamped one),
        capped at :data:`CMP_LDOT_MAX`. Needs a ``momentum_weight`` > 0 to act.

        ``None`` or a zero offset asks for dL/dt = 0 at the task's lighter weight,
        :data:`CMP_IDLE_WEIGHT` (at most ``momentum_weight``): a light damping of the
        body's angular momentum. Holding it at the full weight fought the momentum a
        walk's swing leg carries: the fast walk under end-of-step followed its plan at
        12.6 mm RMS (4.8 mm at the lighter weight, 4.7 without the task).
        """
        c = self._constants.view
        wanted = c.ldot_wanted
        if offset is None or (offset[0] == 0.0 and offset[1] == 0.0):
            wanted[:] = 0.0
            c.momentum_weight[...] = self._idle_weight
            return
        c.momentum_weight[...] = self._momentum_weight
        fz = self._weight
        lx, ly = -fz * float(offset[1]), fz * float(offset[0])
        n = math.hypot(lx, ly)
        if n > CMP_LDOT_MAX:
            lx, ly = lx * CMP_LDOT_MAX / n, ly * CMP_LDOT_MAX / n
        wanted[0], wanted[1], wanted[2] = lx, ly, 0.0

    @property
    def filtered_ldot(self) -> np.ndarray:
        """The dL/dt low-pass filter's state (3,) [N m], world frame: what the next
        :meth:`solve`'s multibody offset uses (a writable view of the controller's)."""
        return self._constants.view.ldot

    @property
    def torques_at_limit(self) -> int:
        """The number of motor torques at a bound of their range in the last solve."""
        return int(self._constants.view.at_limit)

    def last_qp(self) -> WbcQp:
        """The QP of the last :meth:`solve` (copies; raises RuntimeError before any)."""
        ws = self._last
        if ws is None:
            raise RuntimeError("no QP solved yet")
        nv = self.nv
        H = ws.G.copy()
        H[:nv, :nv] = ws.Hd
        g = np.zeros(ws.n)
        g[:nv] = ws.gd
        n_pyr = 4 * ws.states.shape[0]
        return WbcQp(
            H, g, ws.A.copy(), ws.b.copy(), -ws.C[:, 8 : 8 + n_pyr].T.copy(), ws.D.copy(),
            ws.d_lo.copy(), ws.d_hi.copy(), ws.x.copy(), ws.states.copy(), ws.tstates.copy(),
            ws.jacobians.copy(), ws.accelerations.copy(),
        )  # fmt: skip

    def guess_active_set(self, corner_state: int | None = None, torque_state: int | None = None):
        """Overwrite the active-set guess that the next solve of the last solve's layout
        starts from (a warm start; any guess gives the optimum, a good one sooner):
        every corner to ``corner_state`` (-1 unloaded, else the bit mask of its active
        pyramid rows) and every torque row to ``torque_state`` (0 free, 1 at its upper
        bound, -1 at its lower). Raises RuntimeError before any solve."""
        ws = self._last
        if ws is None:
            raise RuntimeError("no QP solved yet")
        if corner_state is not None:
            ws.states[:] = corner_state
        if torque_state is not None:
            ws.tstates[:] = torque_state
