"""Compiled kernels of the IK (docs/design.md#whole-body-ik): all but the Pinocchio pass.

:class:`~biped_dcm.robot.ik.WholeBodyIK` runs, per evaluated configuration, one Pinocchio
pass in Python (``computeJointJacobians``, two ``updateFramePlacement``,
``jacobianCenterOfMass``); these kernels read Pinocchio's own output arrays (``data.J``,
``data.Jcom``, ``data.com[0]``, ``data.oMf[sole]``: views that Pinocchio rewrites in place)
and do the rest: the sole Jacobians in ``LOCAL_WORLD_ALIGNED``, the pelvis-frame residual,
the eq. (39) step with its two 6 x 6 solves (:mod:`biped_dcm.robot.eq39_kernels`), step
capping, clipping and halving, the tolerance checks, and the resulting base pose and
quaternion.

The solver's state is one record, :data:`IK_STATE` (targets, settings, iterates, results,
scratch: named fields, :mod:`biped_dcm.robot.layout`), plus the residual-norm history
(``max_iterations + 1`` floats). :func:`start` stores a solve's targets, :func:`resume`
iterates until it needs a Pinocchio pass or is done; Python reads the results by name
(``errors``, ``iterations``, ``joints``).

Determinism: no BLAS/LAPACK and no ``fastmath`` in here, only plain loops in a fixed
order, so a run is bit-identical across processes whatever the arrays' alignment.

The readable reference of the same mathematics is :func:`~biped_dcm.robot.eq39.eq39_step`
(numpy, LAPACK); the tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import from_dtype, types

from biped_dcm.robot.eq39_kernels import EQ39_WORK, eq39_into
from biped_dcm.robot.jit import njit
from biped_dcm.robot.layout import F64, I64, record
from biped_dcm.robot.nb_spatial import (
    frame_jacobian_lwa_block,
    log3,
    matmul3,
    matmul3_bt,
    quaternion_xyzw,
)

__all__ = [
    "CONVERGED",
    "FAIL_ITERATIONS",
    "FAIL_NON_FINITE",
    "FAIL_STUCK",
    "IK_STATE",
    "NEED_PASS",
    "resume",
    "start",
    "write_solution",
]

# Status codes of :func:`resume`.
NEED_PASS = 0  # run the Pinocchio pass at ``q_pin`` and call :func:`resume` again
CONVERGED = 1
FAIL_ITERATIONS = 2
FAIL_NON_FINITE = 3
FAIL_STUCK = 4

#: The solver's state. "Limb order": limb 1's six joints, then limb 2's. Rotations (3, 3).
IK_STATE = record(
    # The targets of the solve (start), world frame.
    ("stance", I64),  # 0: the left leg is limb 1, 1: the right
    ("stance_rotation", F64, (3, 3)),  # R1,ref
    ("stance_position", F64, 3),  # p1,ref [m]
    ("base_rotation", F64, (3, 3)),  # R_o,ref
    ("com", F64, 3),  # c_ref [m]
    ("swing_position", F64, 3),  # p2,ref [m]
    ("swing_rotation", F64, (3, 3)),  # R2,ref
    # The settings (WholeBodyIK's constructor).
    ("threshold", F64),  # damped_solve's threshold and maximum damping
    ("max_damping", F64),
    ("max_step", F64),  # max_joint_step [rad]
    ("tol2", F64, 4),  # squared tolerances, residual order (base, com, swing, swing rot.)
    ("lower", F64, 12),  # joint limits [rad], Pinocchio order (the last 12 of q)
    ("upper", F64, 12),
    ("q_left", I64),  # index in q of the left leg's first joint (its six are contiguous)
    ("q_right", I64),
    ("v_left", I64),  # ... in v
    ("v_right", I64),
    ("max_iterations", I64),
    ("max_halvings", I64),
    # The accepted iterate: joints, residual [e_o, dc, dx2] (pelvis frame), its four
    # squared norms and its norm, the base pose R_o^T, p_o that it implies.
    ("joints", F64, 12),
    ("e", F64, 12),
    ("err2", F64, 4),
    ("norm", F64),
    ("base_rotation_t", F64, (3, 3)),
    ("base_position", F64, 3),
    # The trial point, alike; the step and its scale.
    ("trial", F64, 12),
    ("e_trial", F64, 12),
    ("err2_trial", F64, 4),
    ("trial_base_rotation_t", F64, (3, 3)),
    ("trial_base_position", F64, 3),
    ("dq", F64, 12),
    ("alpha", F64),
    ("phase", I64),  # 0: evaluating the initial guess, 1: a trial step
    ("halvings", I64),  # halvings of the current step so far
    # Results: updates applied, residual norms at the accepted joints (residual order),
    # values written into the history.
    ("iterations", I64),
    ("errors", F64, 4),
    ("n_history", I64),
    # Scratch: the step's Jacobians (pelvis frame), eq39_into's, two rotations.
    ("J1", F64, (6, 6)),
    ("J2", F64, (6, 6)),
    ("Jc1", F64, (3, 6)),
    ("Jc2", F64, (3, 6)),
    ("eq39", EQ39_WORK),
    ("rot", F64, (3, 3)),
    ("rot2", F64, (3, 3)),
)


# ---------------------------------------------------------------------------- the solver


@njit
def _leg_offsets(s) -> tuple[int, int]:
    """First q index of limb 1 and of limb 2."""
    if s.stance == 0:
        return s.q_left, s.q_right
    return s.q_right, s.q_left


@njit
def _set_trial(s, q_pin: np.ndarray, q_eval: np.ndarray) -> bool:
    """Clip ``s.trial`` into the limits, write it into ``q_pin``; True if it needs a pass."""
    q1, q2 = _leg_offsets(s)
    q0 = min(s.q_left, s.q_right)
    trial, lower, upper = s.trial, s.lower, s.upper
    changed = False
    for limb, qs in ((0, q1), (1, q2)):
        for i in range(6):
            lim = qs - q0 + i
            x = min(max(trial[6 * limb + i], lower[lim]), upper[lim])
            trial[6 * limb + i] = x
            q_pin[qs + i] = x
            if not q_eval[qs + i] == x:  # NaN in q_eval: never evaluated
                changed = True
    return changed


# The targets come in any layout (SE3 views are Fortran-ordered, copies C-ordered, the
# identity read-only): one compiled version for all, instead of one per combination.
_ANY2 = types.Array(types.float64, 2, "A", readonly=True)
_ANY1 = types.Array(types.float64, 1, "A", readonly=True)
_VEC = types.float64[::1]
_STATE = types.Array(from_dtype(IK_STATE), 1, "C")


@njit(
    types.int64(
        types.int64, _ANY2, _ANY1, _ANY1, _ANY2, _ANY1, _ANY2, _ANY1, _STATE, _VEC, _VEC,
    ),
)  # fmt: skip
def start(
    stance: int,
    stance_rotation: np.ndarray,
    stance_position: np.ndarray,
    com: np.ndarray,
    swing_rotation: np.ndarray,
    swing_position: np.ndarray,
    base_rotation: np.ndarray,
    q_init: np.ndarray,
    state: np.ndarray,
    q_pin: np.ndarray,
    q_eval: np.ndarray,
) -> int:
    """Begin a solve: store the targets in ``state`` ((1,) :data:`IK_STATE`), clip the
    initial joints into ``q_pin``.

    Returns 1 if Pinocchio's data do not hold ``q_pin`` yet (``q_eval`` differs: run the
    pass), 0 if they do (the warm start of the closed loop); then call :func:`resume`.
    """
    s = state[0]
    for i in range(3):
        for j in range(3):
            s.stance_rotation[i, j] = stance_rotation[i, j]
            s.base_rotation[i, j] = base_rotation[i, j]
            s.swing_rotation[i, j] = swing_rotation[i, j]
    for i in range(3):
        s.stance_position[i] = stance_position[i]
        s.com[i] = com[i]
        s.swing_position[i] = swing_position[i]
    s.stance = stance
    s.iterations = 0
    s.halvings = 0
    s.phase = 0
    s.n_history = 0
    q1, q2 = _leg_offsets(s)
    for i in range(6):
        s.trial[i] = q_init[q1 + i]
        s.trial[6 + i] = q_init[q2 + i]
    return 1 if _set_trial(s, q_pin, q_eval) else 0


@njit
def _residual(
    s,
    com: np.ndarray,
    t_left: np.ndarray,
    R_left: np.ndarray,
    t_right: np.ndarray,
    R_right: np.ndarray,
) -> None:
    """Pelvis-frame residual ``[e_o, dc, dx2]`` and base pose at the evaluated joints, into
    the trial fields.

    ``R_o^T = R1 R1,ref^T`` (``R1`` the stance sole rotation, base at the identity),
    ``p_o = p1,ref - R_o r1``; ``e_o = log(R_o^T R_o,ref)``, ``dc = R_o^T (c_ref - p_o) - c``,
    the swing position alike, the swing rotation ``log(R_o^T R2,ref R2^T)``: the world
    residuals rotated into the pelvis frame (``R^T log(A) = log(R^T A R)``).
    """
    if s.stance == 0:
        r1, R1, r2, R2 = t_left, R_left, t_right, R_right
    else:
        r1, R1, r2, R2 = t_right, R_right, t_left, R_left
    Ro_T = s.trial_base_rotation_t
    p_o = s.trial_base_position
    matmul3_bt(R1, s.stance_rotation, Ro_T)
    p1 = s.stance_position
    for i in range(3):
        p_o[i] = p1[i] - ((Ro_T[0, i] * r1[0] + Ro_T[1, i] * r1[1]) + Ro_T[2, i] * r1[2])
    e = s.e_trial
    tmp, tmp2 = s.rot, s.rot2
    matmul3(Ro_T, s.base_rotation, tmp)
    log3(tmp, e[0:3])
    c_ref, p2_ref = s.com, s.swing_position
    dc0, dc1, dc2 = c_ref[0] - p_o[0], c_ref[1] - p_o[1], c_ref[2] - p_o[2]
    dp0, dp1, dp2 = p2_ref[0] - p_o[0], p2_ref[1] - p_o[1], p2_ref[2] - p_o[2]
    for i in range(3):
        e[3 + i] = ((dc0 * Ro_T[i, 0] + dc1 * Ro_T[i, 1]) + dc2 * Ro_T[i, 2]) - com[i]
        e[6 + i] = ((dp0 * Ro_T[i, 0] + dp1 * Ro_T[i, 1]) + dp2 * Ro_T[i, 2]) - r2[i]
    matmul3(Ro_T, s.swing_rotation, tmp)
    matmul3_bt(tmp, R2, tmp2)
    log3(tmp2, e[9:12])
    err2 = s.err2_trial
    for t in range(4):
        x0, x1, x2 = e[3 * t], e[3 * t + 1], e[3 * t + 2]
        err2[t] = (x0 * x0 + x1 * x1) + x2 * x2


@njit
def _step(
    s,
    J_world: np.ndarray,
    J_com: np.ndarray,
    com: np.ndarray,
    t_left: np.ndarray,
    t_right: np.ndarray,
) -> None:
    """``s.dq`` = eq. (39) at the evaluated (= accepted) joints, pelvis frame."""
    J1, J2, Jc1, Jc2 = s.J1, s.J2, s.Jc1, s.Jc2
    if s.stance == 0:
        r1, r2, v1, v2 = t_left, t_right, s.v_left, s.v_right
    else:
        r1, r2, v1, v2 = t_right, t_left, s.v_right, s.v_left
    frame_jacobian_lwa_block(J_world, r1, v1, J1)
    frame_jacobian_lwa_block(J_world, r2, v2, J2)
    for i in range(3):
        for j in range(6):
            Jc1[i, j] = J_com[i, v1 + j]
            Jc2[i, j] = J_com[i, v2 + j]
    eq39_into(
        J1, J2, Jc1, Jc2, com, r1, r2, s.e, s.threshold, s.max_damping, s.dq, s.eq39
    )  # fmt: skip


@njit
def resume(
    state: np.ndarray,
    history: np.ndarray,
    q_pin: np.ndarray,
    q_eval: np.ndarray,
    J_world: np.ndarray,
    J_com: np.ndarray,
    com: np.ndarray,
    t_left: np.ndarray,
    R_left: np.ndarray,
    t_right: np.ndarray,
    R_right: np.ndarray,
    q_out: np.ndarray,
) -> int:
    """Continue a solve, Pinocchio's data (the array arguments after ``q_eval``) now
    holding ``q_pin``: the solver's iteration (see
    :meth:`~biped_dcm.robot.ik.WholeBodyIK.solve_trusted`) up to the next configuration
    that needs a Pinocchio pass, or to the end.

    Args:
        state: ``(1,)`` :data:`IK_STATE`, as :func:`start` left it.
        history: ``(max_iterations + 1,)`` out: the residual norm at the initial guess and
            after each update (``state.n_history`` values).

    Returns:
        :data:`NEED_PASS` (pass at ``q_pin``, then call again), :data:`CONVERGED`
        (``q_out`` is the solution: base position, quaternion x y z w, joints) or a failure
        code; either way the results (``iterations``, ``errors``) and the accepted
        ``joints`` are in ``state``.
    """
    s = state[0]
    for i in range(q_pin.shape[0]):
        q_eval[i] = q_pin[i]
    while True:
        _residual(s, com, t_left, R_left, t_right, R_right)
        e2 = s.err2_trial
        norm = math.sqrt(((e2[0] + e2[1]) + e2[2]) + e2[3])
        if s.phase == 1:
            if not norm < s.norm:
                s.alpha *= 0.5
                s.halvings += 1
                if s.halvings > s.max_halvings:
                    return FAIL_STUCK
                _trial(s)
                if _set_trial(s, q_pin, q_eval):
                    return NEED_PASS
                continue
            s.iterations += 1
        _accept(s, norm)
        history[s.n_history] = norm
        s.n_history += 1
        done = True
        for i in range(4):
            if not s.err2[i] < s.tol2[i]:
                done = False
        if done:
            _write_solution(s, q_out)
            return CONVERGED
        if s.iterations == s.max_iterations:
            return FAIL_ITERATIONS
        _step(s, J_world, J_com, com, t_left, t_right)
        biggest = 0.0
        for i in range(12):
            x = s.dq[i]
            if not math.isfinite(x):
                return FAIL_NON_FINITE
            biggest = max(biggest, abs(x))
        s.alpha = min(1.0, s.max_step / biggest) if biggest > 0.0 else 1.0
        s.halvings = 0
        s.phase = 1
        _trial(s)
        if _set_trial(s, q_pin, q_eval):
            return NEED_PASS


@njit
def _accept(s, norm: float) -> None:
    """The evaluated trial point becomes the accepted iterate."""
    for i in range(12):
        s.joints[i] = s.trial[i]
        s.e[i] = s.e_trial[i]
    for i in range(3):
        for j in range(3):
            s.base_rotation_t[i, j] = s.trial_base_rotation_t[i, j]
        s.base_position[i] = s.trial_base_position[i]
    for i in range(4):
        s.err2[i] = s.err2_trial[i]
        s.errors[i] = math.sqrt(s.err2_trial[i])
    s.norm = norm


@njit
def _trial(s) -> None:
    alpha = s.alpha
    for i in range(12):
        s.trial[i] = s.joints[i] + alpha * s.dq[i]


@njit
def write_solution(state: np.ndarray, q_out: np.ndarray) -> None:
    """``q_out`` from the accepted iterate of ``state`` ((1,) :data:`IK_STATE`), as a
    converged solve writes it (for a solve stopped close enough to its targets)."""
    _write_solution(state[0], q_out)


@njit
def _write_solution(s, q_out: np.ndarray) -> None:
    """``q_out``: base position p_o, quaternion of R_o (x y z w), the joints."""
    Ro = s.rot
    for i in range(3):
        for j in range(3):
            Ro[i, j] = s.base_rotation_t[j, i]
    for i in range(3):
        q_out[i] = s.base_position[i]
    quaternion_xyzw(Ro, q_out[3:7])
    q1, q2 = _leg_offsets(s)
    for i in range(6):
        q_out[q1 + i] = s.joints[i]
        q_out[q2 + i] = s.joints[6 + i]
