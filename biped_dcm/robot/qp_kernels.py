"""The whole-body QP's tick (:mod:`biped_dcm.robot.wbc`), compiled: its buffers and the
one call the 1 kHz loop makes.

The QP, with unknowns ``x = [dv (nv,), f / FORCE_SCALE (3 per sole corner)]``::

    min 1/2 x^T H x + g^T x   s.t.  A x = b (8 rows),  P f_c <= 0 for every corner c,
                                   d_lo <= D x <= d_hi (one row per motor)

in four steps, one module each:

- :mod:`biped_dcm.robot.qp_assembly`: the tasks, the dynamics and CoP rows (the command
  clamped into the corners' hull, :mod:`biped_dcm.robot.qp_clamp`), the torque rows;
- :mod:`biped_dcm.robot.qp_active_set`: the optimum by an active-set iteration
  warm-started from last tick's active set (corner and torque states), each step a KKT
  solve of :mod:`biped_dcm.robot.qp_kkt`;
- :mod:`biped_dcm.robot.qp_torques`: joint torques, corner forces and their CoP, the
  dL/dt filter of the multibody offset.

Here, the buffers, each declared once as a record of named fields
(:mod:`biped_dcm.robot.layout`):

- :func:`constants_layout`: the controller's gains, weights, limits and model constants,
  and the dL/dt filter's state (one per controller);
- :func:`workspace_layout`: one stance and swing layout's QP, solution and states (one
  record per number of stance feet and swing task or none, all of one type, sized for
  double support; :func:`views` gives its fields at the layout's shapes);

and :func:`tick`, all of one tick in one call, from Pinocchio's arrays after
``computeAllTerms`` and ``updateFramePlacements`` (passed as arrays: views of
``pin.Data`` that Pinocchio rewrites in place), and :func:`finish` after a solve found
otherwise (the caller's fallback solver).

Reproducibility: plain loops, no BLAS/LAPACK and no fastmath, so no result depends on
vectorisation or on where numpy put an array (OpenBLAS rounds differently for
differently aligned inputs): the same inputs give the same bits in every process.
"""

from __future__ import annotations

from collections import namedtuple
from functools import cache

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.robot.layout import F64, I64, Buffer, record
from biped_dcm.robot.nb_spatial import frame_classical_acceleration_lwa, frame_jacobian_lwa
from biped_dcm.robot.qp_active_set import (
    AT_TORQUE_LIMIT,
    MAX_STEPS,
    TOLERANCE,
    TORQUE_TOLERANCE,
    UNLOADED,
    UNLOADED_STATE,
    learn_states,
    solve_from_states,
    solve_on_states,
)
from biped_dcm.robot.qp_assembly import FORCE_SCALE, assemble, torque_rows
from biped_dcm.robot.qp_clamp import clamp_to_hull
from biped_dcm.robot.qp_torques import count_at_limit, outputs, update_ldot

__all__ = [
    "AT_TORQUE_LIMIT",
    "BAD_HULL",
    "FORCE_SCALE",
    "MAX_FEET",
    "MAX_STEPS",
    "MISS",
    "OK",
    "QpWork",
    "TOLERANCE",
    "TORQUE_TOLERANCE",
    "UNLOADED",
    "UNLOADED_STATE",
    "clamp_to_hull",
    "constants_layout",
    "filter_ldot",
    "finish",
    "frame_classical_acceleration_lwa",
    "frame_jacobian_lwa",
    "learn_states",
    "new_workspace",
    "solve_from_states",
    "solve_on_states",
    "tick",
    "update_ldot",
    "views",
    "warm_up",
    "warm_up_fallback",
    "workspace_layout",
    "workspace_views",
]

# Status codes of tick.
OK = 0
MISS = 1  # the active-set iteration did not solve the QP (the caller's fallback does)
BAD_HULL = 2  # the stance corners' hull has no area (no support polygon)


@cache
def constants_layout(nv: int) -> np.dtype:
    """The controller's record for ``nv`` velocities (``nj = nv - 6`` motors): gains and
    weights (:class:`biped_dcm.robot.wbc.WbcGains`), the friction and torque limits, the
    sole geometry, the dL/dt filter's state and the last solve's summary."""
    nj = nv - 6
    return record(
        ("kp", F64),  # joint-space task PD [1/s^2], [1/s]
        ("kd", F64),
        ("task_kp", F64),  # trunk and swing tasks' PD
        ("task_kd", F64),
        ("contact_damping", F64),  # k_c [1/s]
        ("trunk_weight", F64),
        ("trunk_yaw_weight", F64),  # the trunk task's row about the vertical
        ("momentum_weight", F64),  # the angular momentum rate task's (0: no such task)
        ("ldot_wanted", F64, 3),  # [N m] that task's target dL/dt (the CMP strategy's)
        ("swing_weight", F64),
        ("swing_height_weight", F64),  # the swing task's vertical row
        ("contact_weight", F64),
        ("force_weight", F64),  # h_f, the force block of H (QP units)
        ("mu", F64),  # mu_p of the friction pyramid
        ("cop_margin", F64),  # [m] the solved CoP keeps this far inside the corners' hull
        ("lip_exact", I64),  # 1: shift the CoP by the multibody offset
        ("ldot_alpha", F64),  # 1 - exp(-dt / time constant): the dL/dt filter's gain
        ("half_weight", F64),  # [N] half the robot's weight, the floor of fz
        ("fz", F64),  # [N] vertical force of the multibody offset (last solve's, floored)
        ("ldot", F64, 3),  # filtered dL/dt [N m]
        ("total_fz", F64),  # [N] the last solve's total vertical force
        ("at_limit", I64),  # the number of motor torques at a bound in the last solve
        # the last solve's active-set steps (qp_active_set.solve_from_states: 0 the guess
        # was the optimum, -1 not solved)
        ("qp_steps", I64),
        # Joint-space weights: no swing, the left swinging, the right swinging.
        ("posture_weights", F64, (3, nv)),
        ("damping", F64, nj),  # joint damping [N m s/rad], Pinocchio joint order
        ("corners_in_sole", F64, (4, 3)),  # [m]
        ("sole_in_joint", F64, (2, 3)),  # the sole frames' positions in their joints' [m]
        ("torque_min", F64, nj),  # the motors' range [N m], Pinocchio order (+-inf: none)
        ("torque_max", F64, nj),
        ("mj_from_pin", I64, nj),  # Pinocchio's joint index of each MuJoCo actuator
        # 1 on the velocity columns of the chains of the left and right sole joints and
        # of the base joint, else 0.
        ("chains", I64, (3, nv)),
    )


#: Stance soles of the largest layout (double support): every workspace's record is sized
#: for it, so that all layouts share one record type and :func:`tick` is compiled (and
#: loaded from the kernel cache, ~75 ms each) once, not once per layout.
MAX_FEET = 2


@cache
def workspace_layout(nv: int) -> np.dtype:
    """The record of one stance and swing layout's QP, solution and states, for ``nv``
    velocities (``nj = nv - 6`` motors), sized for :data:`MAX_FEET` stance soles.

    Its ``n_feet`` field says how many it is for (``nc = 4 n_feet`` corners, ``n = nv + 3
    nc`` unknowns); :func:`views` gives the fields at that layout's shapes. The fields whose
    size depends on the layout hold their rows (``corners``, ``forces``) or elements first
    and leave the rest unused; the matrices whose columns do (``A``, ``JcT``, ``D``) are
    stored flat, C-ordered at their layout's shape (:func:`views` reshapes them)."""
    nc = 4 * MAX_FEET
    n = nv + 3 * nc
    nj = nv - 6
    return record(
        ("n_feet", I64),  # the layout's stance soles (1 or 2)
        # The QP (qp_assembly).
        ("Hd", F64, (nv, nv)),  # H_dv
        ("gd", F64, nv),  # g_dv
        ("A", F64, 8 * n),  # (8, n): 6 floating-base dynamics rows, 2 CoP rows
        ("b", F64, 8),
        ("JcT", F64, nv * 3 * nc),  # (nv, 3 nc): J_c^T, forces in N
        ("corners", F64, (nc, 3)),  # [m], world frame
        ("cop_used", F64, 2),  # [m] the CoP of the CoP rows
        ("D", F64, nj * n),  # (nj, n): the motor torque rows
        ("d_lo", F64, nj),  # and their range [N m]
        ("d_hi", F64, nj),
        # The solution and its multipliers (qp_active_set.solve_from_states).
        ("x", F64, n),
        ("y", F64, 8),
        ("z", F64, 4 * nc),
        ("w", F64, nj),
        # The outputs (qp_torques.outputs).
        ("tau", F64, nj),  # [N m], MuJoCo actuator order
        ("dv", F64, nv),
        ("forces", F64, (nc, 3)),  # [N], world frame
        ("cop", F64, 2),  # [m]
        # LOCAL_WORLD_ALIGNED Jacobians (stance soles 0, 1, the swing sole, the base joint)
        # and the soles' classical accelerations, gathered from Pinocchio's arrays.
        ("jacobians", F64, (4, 6, nv)),
        ("accelerations", F64, (3, 6)),
        # The active set: corner states (qp_active_set: -1 unloaded, else the bit mask of
        # the active pyramid rows) and torque-row states (0 free, 1 at d_hi, -1 at d_lo);
        # the guess in, the solution's out.
        ("states", I64, nc),
        ("tstates", I64, nj),
    )


#: A workspace's fields at its layout's shapes (:func:`views`), ``nc = 4 n_feet``
#: corners, ``n = nv + 3 nc`` unknowns: ``A`` (8, n), ``JcT`` (nv, 3 nc), ``corners`` and
#: ``forces`` (nc, 3), ``D`` (nj, n), ``x`` (n,), ``z`` (4 nc,), ``states`` (nc,); the
#: others as :func:`workspace_layout` declares them.
QpWork = namedtuple(
    "QpWork",
    (
        "Hd", "gd", "A", "b", "JcT", "corners", "cop_used", "D", "d_lo", "d_hi",
        "x", "y", "z", "w", "tau", "dv", "forces", "cop", "jacobians", "accelerations",
        "states", "tstates",
    ),
)  # fmt: skip


def new_workspace(nv: int, n_feet: int) -> Buffer:
    """A zeroed workspace record (:func:`workspace_layout`) for ``n_feet`` (1 to
    :data:`MAX_FEET`) stance soles."""
    work = Buffer(workspace_layout(nv))
    work.view.n_feet[...] = n_feet
    return work


def workspace_views(workspace: np.ndarray) -> QpWork:
    """:func:`views` for Python: the same views, each holding a reference to
    ``workspace`` (the compiled function's arrays do not keep its memory alive)."""
    start = workspace.__array_interface__["data"][0]
    out = []
    for name, view in zip(QpWork._fields, views(workspace), strict=True):
        offset = view.__array_interface__["data"][0] - start
        if offset < 0 or offset + view.nbytes > workspace.nbytes:
            raise RuntimeError(f"the workspace view {name} lies outside its record")
        out.append(np.ndarray(view.shape, view.dtype, buffer=workspace, offset=offset))
    return QpWork(*out)


@njit
def views(workspace) -> QpWork:
    """The fields of the workspace record ``workspace`` (1,) at its layout's shapes
    (:data:`QpWork`): views of its memory, C-contiguous. In the kernels; Python reads
    them through :func:`workspace_views`."""
    s = workspace[0]
    nv = s.Hd.shape[0]
    nc = 4 * s.n_feet
    n = nv + 3 * nc
    nj = nv - 6
    return QpWork(
        s.Hd, s.gd, s.A[: 8 * n].reshape((8, n)), s.b,
        s.JcT[: nv * 3 * nc].reshape((nv, 3 * nc)), s.corners[:nc], s.cop_used,
        s.D[: nj * n].reshape((nj, n)), s.d_lo, s.d_hi, s.x[:n], s.y, s.z[: 4 * nc], s.w,
        s.tau, s.dv, s.forces[:nc], s.cop, s.jacobians, s.accelerations, s.states[:nc],
        s.tstates,
    )  # fmt: skip


@njit
def _sole(
    k, side, J_world,
    R_left, p_left, R_left_joint, v_left_joint, a_left_joint,
    R_right, p_right, R_right_joint, v_right_joint, a_right_joint,
    J_out, acc_out,
):  # fmt: skip
    """Sole ``side``'s (0 left, 1 right) LOCAL_WORLD_ALIGNED Jacobian and classical
    acceleration into ``J_out``, ``acc_out``, from Pinocchio's arrays (:func:`tick`);
    returns the sole frame's position (3,) and rotation (3, 3)."""
    if side == 0:
        p, R, R_joint, v_joint, a_joint = p_left, R_left, R_left_joint, v_left_joint, a_left_joint
    else:
        p, R, R_joint, v_joint, a_joint = (
            p_right, R_right, R_right_joint, v_right_joint, a_right_joint
        )  # fmt: skip
    frame_jacobian_lwa(J_world, p, k.chains[side], J_out)
    frame_classical_acceleration_lwa(R_joint, v_joint, a_joint, k.sole_in_joint[side], acc_out)
    return p, R


@njit
def tick(
    constants, workspace,
    M, nle, J, R_base, p_base, Ag, dAg,
    R_left, p_left, R_left_joint, v_left_joint, a_left_joint,
    R_right, p_right, R_right_joint, v_right_joint, a_right_joint,
    e, v, v_ref, a_ref, cop, log_base,
    stance0, stance1, swing_side, log_sw, p_sw_ref, v_sw_ref, a_sw_ref,
) -> int:  # fmt: skip
    """One tick of the whole-body QP: the frame terms gathered, :func:`assemble`,
    :func:`torque_rows`, :func:`solve_from_states` from the workspace's states (its
    steps into the constants' ``qp_steps``), and :func:`finish`.

    Args:
        constants: (1,) record of :func:`constants_layout` (the filter state updated).
        workspace: (1,) record of :func:`workspace_layout` of this stance and swing layout
            (its ``n_feet`` that of ``stance0, stance1``): its ``states``, ``tstates``
            the guess in, the solution's out.
        M, nle, J, R_base, p_base, Ag, dAg: Pinocchio's ``data.M`` (nv, nv), ``data.nle``
            (nv,), ``data.J`` (6, nv), the base joint's rotation (3, 3) and position (3,)
            (``data.oMi[1]``), the centroidal map and its rate ``data.Ag``, ``data.dAg``
            (6, nv).
        R_left, p_left, R_left_joint, v_left_joint, a_left_joint: the left sole frame's
            rotation (3, 3) and position (3,) (``data.oMf``), its joint's rotation
            (``data.oMi``), velocity and acceleration (6,) (``data.v``, ``data.a``); then
            the same of the right sole.
        e, v, v_ref, a_ref: ``q_ref - q`` (nv,) (Pinocchio's difference), the measured
            velocity, the setpoint's velocity and acceleration.
        cop: the commanded CoP (2,) [m], before the multibody offset.
        log_base: log3 of the base rotation (3,).
        stance0, stance1: the stance sides (0 left, 1 right; stance1 -1 in single support).
        swing_side: the swing task's side, -1 for none; then its log3 (3,) and its position,
            velocity, acceleration references (3,) [m, m/s, m/s^2] (ignored without).

    Returns:
        OK (the outputs in the workspace), BAD_HULL, or MISS (the QP assembled in the
        workspace, x a trial: the caller solves it otherwise and calls :func:`finish`).
    """
    k = constants[0]
    s = views(workspace)
    n_feet = 1 if stance1 < 0 else 2
    jac, acc = s.jacobians, s.accelerations
    p0, R0 = _sole(
        k, stance0, J,
        R_left, p_left, R_left_joint, v_left_joint, a_left_joint,
        R_right, p_right, R_right_joint, v_right_joint, a_right_joint, jac[0], acc[0],
    )  # fmt: skip
    p1, R1 = p0, R0
    if n_feet == 2:
        p1, R1 = _sole(
            k, stance1, J,
            R_left, p_left, R_left_joint, v_left_joint, a_left_joint,
            R_right, p_right, R_right_joint, v_right_joint, a_right_joint, jac[1], acc[1],
        )  # fmt: skip
    has_swing = swing_side >= 0
    p_sw = p_sw_ref
    w = k.posture_weights[0]
    if has_swing:
        p_sw, _ = _sole(
            k, swing_side, J,
            R_left, p_left, R_left_joint, v_left_joint, a_left_joint,
            R_right, p_right, R_right_joint, v_right_joint, a_right_joint, jac[2], acc[2],
        )  # fmt: skip
        w = k.posture_weights[1 + swing_side]
    cx, cy = cop[0], cop[1]
    if k.lip_exact != 0:
        # the multibody offset (e_z x dL/dt) / F_z (see biped_dcm.robot.wbc), of the dL/dt
        # not asked for: the CMP strategy's wanted rate moves the CMP on purpose, as far
        # as the body delivers it (the filtered rate's share along the wanted one, in
        # [0, 1]); what it does not deliver is not made up for by the CoP
        fz = k.fz
        lx, ly = k.ldot[0], k.ldot[1]
        wx, wy = k.ldot_wanted[0], k.ldot_wanted[1]
        wanted2 = wx * wx + wy * wy
        if wanted2 > 0.0:
            share = min(max((lx * wx + ly * wy) / wanted2, 0.0), 1.0)
            lx, ly = lx - share * wx, ly - share * wy
        cx = cx + -ly / fz
        cy = cy + lx / fz
    # The base joint's Jacobian (the trunk task reads its angular rows).
    frame_jacobian_lwa(J, p_base, k.chains[2], jac[3])
    if not assemble(
        k, s, M, nle, e, a_ref, v_ref, v, w, R_base, log_base,
        has_swing, p_sw, log_sw, p_sw_ref, v_sw_ref, a_sw_ref,
        n_feet, p0, R0, p1, R1, cx, cy, Ag, dAg,
    ):  # fmt: skip
        return BAD_HULL
    torque_rows(M, nle, v, k.damping, s.JcT, k.torque_min, k.torque_max, s.D, s.d_lo, s.d_hi)
    k.qp_steps = solve_from_states(
        s.Hd, s.gd, s.A, s.b, s.D, s.d_lo, s.d_hi, s.states, s.tstates, k.mu, k.force_weight,
        s.x, s.y, s.z, s.w, MAX_STEPS,
    )  # fmt: skip
    if k.qp_steps < 0:
        return MISS
    _finish(k, s, M, nle, Ag, dAg, v)
    return OK


@njit
def _finish(k, s, M, nle, Ag, dAg, v) -> None:
    k.at_limit = count_at_limit(s.D, s.x, s.d_lo, s.d_hi)
    k.total_fz = outputs(
        M, nle, v, k.damping, s.JcT, s.x, s.corners, k.mj_from_pin, s.tau, s.dv, s.forces, s.cop
    )
    if k.lip_exact != 0:
        update_ldot(k, Ag, dAg, s.dv, v)


@njit
def finish(constants, workspace, M, nle, Ag, dAg, v) -> None:
    """The outputs of the workspace's x (:func:`outputs`: tau, dv, forces and their CoP,
    into the workspace), the total vertical force ``total_fz`` and the number of torque
    rows within AT_TORQUE_LIMIT of a bound ``at_limit`` into the constants, and the dL/dt
    filter (:func:`update_ldot`). Arguments as :func:`tick`'s."""
    _finish(constants[0], views(workspace), M, nle, Ag, dAg, v)


@njit
def filter_ldot(constants, Ag, dAg, dv, v) -> None:
    """:func:`update_ldot` of the constants record ``constants`` (1,) (the controller's
    filter state), for a solution ``dv``; arguments as :func:`tick`'s."""
    update_ldot(constants[0], Ag, dAg, dv, v)


def _trivial(nv: int):
    """A trivial problem of ``nv`` velocities for the warm-ups (identity rotations and
    mass matrix, no load): the constants, the mass matrix M and a Jacobian-shaped zero
    (as Pinocchio lays them out), and the arguments of :func:`tick` after the workspace,
    before ``stance1, swing_side`` and after them."""
    nj = nv - 6
    consts = Buffer(constants_layout(nv))
    c = consts.view
    c.torque_min[:] = -np.inf
    c.torque_max[:] = np.inf
    c.force_weight[...], c.mu[...], c.cop_margin[...] = 1.0, 0.5, 1e-3
    c.posture_weights[:] = 1.0
    c.fz[...] = 1.0
    c.corners_in_sole[:] = [[0.1, 0.05, 0], [-0.1, 0.05, 0], [-0.1, -0.05, 0], [0.1, -0.05, 0]]
    c.mj_from_pin[:] = np.arange(nj)
    c.chains[:] = 1
    M = np.asfortranarray(np.eye(nv))
    J = np.zeros((6, nv), order="F")
    R = np.asfortranarray(np.eye(3))
    sole = [(R, np.array([0.0, 0.1 * side, 0.0]), R, np.zeros(6), np.zeros(6)) for side in (0, 1)]
    vec, s3 = np.zeros(nv), np.zeros(3)
    before = (M, np.zeros(nv), J, R, np.zeros(3), J, J, *sole[0], *sole[1])
    before += (vec, vec, vec, vec, np.zeros(2), s3, 0)
    return consts, M, J, before, (s3, s3, s3, s3)


#: The workspace layouts the loop uses: (stance feet, stance1, swing side).
_LAYOUTS = ((1, -1, 1), (2, 1, -1))


def warm_up(nv: int = 18) -> None:
    """Compile (first process) or load from the kernel cache (later ones) :func:`tick` for
    the argument types :mod:`biped_dcm.robot.wbc` passes, on a trivial problem, so that
    the first tick of a loop does not pay for it (~0.1 s loading, seconds compiling). The
    fallback's kernels, which a walk never needs, load when a solve first needs them
    (~25 ms each), or with :func:`warm_up_fallback`."""
    consts, _, _, before, after = _trivial(nv)
    for n_feet, stance1, swing_side in _LAYOUTS:
        work = new_workspace(nv, n_feet)
        tick(consts.array, work.array, *before, stance1, swing_side, *after)


def warm_up_fallback(nv: int = 18) -> None:
    """:func:`warm_up` of the kernels the whole-body controller's fallback calls
    (:func:`finish`, :func:`learn_states`, :func:`solve_on_states`) and of
    :func:`solve_from_states` (tests call it on its own): what
    :func:`biped_dcm.backends.mujoco_kernels.load_kernels` loads before worker processes start."""
    consts, M, J, _, _ = _trivial(nv)
    vec = np.zeros(nv)
    for n_feet, _, _ in _LAYOUTS:
        work = new_workspace(nv, n_feet)
        finish(consts.array, work.array, M, np.zeros(nv), J, J, vec)
        w = workspace_views(work.array)
        learn_states(np.zeros(w.x.shape[0]), nv, 0.5, w.states, w.D, w.d_lo, w.d_hi, w.tstates)
        solve_on_states(
            w.Hd, w.gd, w.A, w.b, w.D, w.d_lo, w.d_hi, w.states, w.tstates, 0.5, 1.0,
            w.x, w.y, w.z, w.w,
        )  # fmt: skip
        solve_from_states(
            w.Hd, w.gd, w.A, w.b, w.D, w.d_lo, w.d_hi, w.states, w.tstates, 0.5, 1.0,
            w.x, w.y, w.z, w.w, MAX_STEPS,
        )  # fmt: skip
