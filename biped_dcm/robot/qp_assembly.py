"""The whole-body QP of one tick, assembled (compiled): tasks into the cost, the dynamics
and CoP rows, the motor torque rows.

With the unknowns ``x = [dv (nv,), f / FORCE_SCALE (3 per sole corner)]`` and the
Pinocchio terms of the measured state (M, nle, the frame Jacobians and classical
accelerations the caller gathered, :mod:`biped_dcm.robot.nb_spatial`):

- :func:`assemble`: the joint-space and world-frame tasks (posture, trunk upright, swing
  sole, the centroidal angular momentum rate when asked for, stance soles' zero
  acceleration) into ``H_dv``, ``g_dv``; the corners and the
  contact Jacobian ``J_c^T``; the 6 floating-base dynamics rows and the 2 CoP rows, the
  commanded CoP projected onto the corners' convex hull shrunk by a margin
  (:mod:`biped_dcm.robot.qp_clamp`);
- :func:`torque_rows`: ``D``, ``d_lo``, ``d_hi``, the motor torques as rows of ``x`` and
  their range (``D x`` is each motor's torque less its bias ``h_j + damping_j v_j``).

The problem is solved by :mod:`biped_dcm.robot.qp_active_set`; plain loops in a fixed
order, no fastmath.
"""

from __future__ import annotations

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.robot.qp_clamp import clamp_to_hull

__all__ = ["FORCE_SCALE", "assemble", "torque_rows"]

FORCE_SCALE = 100.0  # [N] unit of the force unknowns inside the QP


@njit
def _add_task(Hd, gd, J, row0, nrow, target, weight) -> None:
    """H_dv += w J^T J, g_dv -= w J^T target for rows row0.. of J (the task's)."""
    nv = Hd.shape[0]
    for i in range(nv):
        acc_g = 0.0
        for r in range(nrow):
            acc_g += J[row0 + r, i] * target[r]
        gd[i] -= weight * acc_g
        for j in range(i + 1):
            acc = 0.0
            for r in range(nrow):
                acc += J[row0 + r, i] * J[row0 + r, j]
            Hd[i, j] += weight * acc


@njit
def _contact_task(J, acc, kc, v, target) -> None:
    """target (6,) = -k_c J v - dJ v: a stance sole's zero-acceleration task."""
    nv = v.shape[0]
    for r in range(6):
        s = 0.0
        for a in range(nv):
            s += J[r, a] * v[a]
        target[r] = -kc * s - acc[r]


@njit
def _contact_columns(J, p, R, corners_in_sole, k, JcT, corners) -> None:
    """Corners of stance sole k (world) and their generalized-force columns of J_c^T:
    a point force f at offset r maps to J_v^T f + J_w^T (r x f)."""
    nv = J.shape[1]
    for c in range(4):
        row = 4 * k + c
        r = np.empty(3)
        for i in range(3):
            r[i] = (
                corners_in_sole[c, 0] * R[i, 0]
                + corners_in_sole[c, 1] * R[i, 1]
                + corners_in_sole[c, 2] * R[i, 2]
            )
            corners[row, i] = p[i] + r[i]
        col = 3 * row
        for a in range(nv):
            # columns of [r]x: e_x -> (0, r_z, -r_y), e_y -> (-r_z, 0, r_x), e_z -> (r_y, -r_x, 0)
            wx, wy, wz = J[3, a], J[4, a], J[5, a]
            JcT[a, col] = J[0, a] + (wy * r[2] - wz * r[1])
            JcT[a, col + 1] = J[1, a] + (-wx * r[2] + wz * r[0])
            JcT[a, col + 2] = J[2, a] + (wx * r[1] - wy * r[0])


@njit
def assemble(
    k, work, M, h, e, a_ref, v_ref, v, w, R_base, log_base,
    has_swing, p_sw, log_sw, p_sw_ref, v_sw_ref, a_sw_ref,
    n_feet, p0, R0, p1, R1, cop_x, cop_y, Ag, dAg,
) -> bool:  # fmt: skip
    """The QP of one tick (see the module docstring and :mod:`biped_dcm.robot.wbc`) into
    the workspace record ``work`` (:func:`biped_dcm.robot.qp_kernels.workspace_layout`).

    Args:
        k: the controller's constants (:func:`biped_dcm.robot.qp_kernels.constants_layout`):
            gains, weights, ``h_f``, ``mu_p``, the sole corners and the CoP margin [m].
        work: reads ``jacobians`` (4, 6, nv) (LOCAL_WORLD_ALIGNED: stance soles 0 and 1,
            the swing sole, the base joint) and ``accelerations`` (3, 6) (the soles'
            classical ones); writes ``Hd`` (lower triangle and upper), ``gd``, the
            equalities ``A`` (8, n), ``b`` (8,), ``JcT`` (nv, 12 n_feet) (forces in N),
            the ``corners`` (4 n_feet, 3) [m] and ``cop_used`` (2,) [m], the CoP of the
            CoP rows.
        M, h: mass matrix (nv, nv) and nonlinear effects (nv,) (Pinocchio).
        e, a_ref, v_ref, v: ``q_ref - q`` (nv,) (Pinocchio's difference), the setpoint's
            acceleration and velocity, the measured velocity.
        w: (nv,) joint-space task weights.
        R_base, log_base: the base joint's rotation (3, 3) and its log3 (3,).
        has_swing, p_sw, log_sw: a swing task, the swing sole's position (3,) [m] and
            log3 (3,); p_sw_ref, v_sw_ref, a_sw_ref its reference (3,) [m, m/s, m/s^2].
        n_feet, p0, R0, p1, R1: the stance soles' number, positions and rotations (the
            second ignored when ``n_feet == 1``).
        cop_x, cop_y: the commanded CoP [m].
        Ag, dAg: the centroidal map and its rate (6, nv) (the angular momentum rate
            task's, when ``k.momentum_weight`` > 0).

    Returns:
        True, or False if the corners' hull has no area (nothing after the corners set).
    """
    J_base, J_sw, acc_sw = work.jacobians[3], work.jacobians[2], work.accelerations[2]
    J0, acc0 = work.jacobians[0], work.accelerations[0]
    J1, acc1 = work.jacobians[1], work.accelerations[1]
    corners_in_sole = k.corners_in_sole
    Hd, gd, A, b, JcT = work.Hd, work.gd, work.A, work.b, work.JcT
    corners, cop_used = work.corners, work.cop_used
    nv = v.shape[0]
    kp, kd = k.kp, k.kd
    task_kp, task_kd, kc = k.task_kp, k.task_kd, k.contact_damping
    # Joint-space task w || dv - dv_des ||^2.
    for i in range(nv):
        dv_des = a_ref[i] + kp * e[i] + kd * (v_ref[i] - v[i])
        gd[i] = -(w[i] * dv_des)
        for j in range(nv):
            Hd[i, j] = 0.0
        Hd[i, i] = w[i]
    # Trunk upright: J_w dv -> -Kp log R - Kd w (world frame).
    target = np.empty(6)
    for i in range(3):
        omega = R_base[i, 0] * v[3] + R_base[i, 1] * v[4] + R_base[i, 2] * v[5]
        target[i] = -task_kp * log_base[i] - task_kd * omega
    _add_task(Hd, gd, J_base, 3, 3, target, k.trunk_weight)
    if k.trunk_yaw_weight != k.trunk_weight:
        # the yaw row has a weight of its own (adds the difference; >= 0 in all)
        _add_task(Hd, gd, J_base, 5, 1, target[2:3], k.trunk_yaw_weight - k.trunk_weight)
    if has_swing:
        vel = np.empty(6)
        for r in range(6):
            s = 0.0
            for a in range(nv):
                s += J_sw[r, a] * v[a]
            vel[r] = s
        for i in range(3):
            target[i] = (
                a_sw_ref[i] + task_kp * (p_sw_ref[i] - p_sw[i]) + task_kd * (v_sw_ref[i] - vel[i])
            ) - acc_sw[i]
            target[3 + i] = (-task_kp * log_sw[i] - task_kd * vel[3 + i]) - acc_sw[3 + i]
        _add_task(Hd, gd, J_sw, 0, 6, target, k.swing_weight)
        if k.swing_height_weight != k.swing_weight:
            # the sole's height has a weight of its own (the rest of the row's weight)
            _add_task(Hd, gd, J_sw, 2, 1, target[2:3], k.swing_height_weight - k.swing_weight)
    if k.momentum_weight > 0.0:
        # The centroidal angular momentum rate dL/dt = (A_g dv + dA_g v)_angular at the
        # wanted one (the CMP strategy, biped_dcm.robot.wbc).
        for r in range(3):
            bias = 0.0
            for a in range(nv):
                bias += dAg[3 + r, a] * v[a]
            target[r] = k.ldot_wanted[r] - bias
        _add_task(Hd, gd, Ag, 3, 3, target, k.momentum_weight)
    _contact_task(J0, acc0, kc, v, target)
    _add_task(Hd, gd, J0, 0, 6, target, k.contact_weight)
    _contact_columns(J0, p0, R0, corners_in_sole, 0, JcT, corners)
    if n_feet == 2:
        _contact_task(J1, acc1, kc, v, target)
        _add_task(Hd, gd, J1, 0, 6, target, k.contact_weight)
        _contact_columns(J1, p1, R1, corners_in_sole, 1, JcT, corners)
    for i in range(nv):
        for j in range(i + 1, nv):
            Hd[i, j] = Hd[j, i]
    # Floating-base dynamics M_b dv + h_b = (J_c^T f)_b, forces in FORCE_SCALE units.
    nf = 12 * n_feet
    for i in range(6):
        for a in range(nv):
            A[i, a] = M[i, a]
        for col in range(nf):
            A[i, nv + col] = -FORCE_SCALE * JcT[i, col]
        b[i] = -h[i]
    # The CoP equality needs the command inside the corners' hull (the loop clamps it to
    # the landed soles, which can differ from the rocking soles by a hair).
    ok, cx, cy = clamp_to_hull(corners, cop_x, cop_y, k.cop_margin)
    if not ok:
        return False
    cop_used[0], cop_used[1] = cx, cy
    # sum_i f_z,i (x_i - p_x) = 0, same in y.
    for row in range(6, 8):
        for col in range(nf):
            A[row, nv + col] = 0.0
        for a in range(nv):
            A[row, a] = 0.0
        b[row] = 0.0
    for c in range(4 * n_feet):
        A[6, nv + 3 * c + 2] = (corners[c, 0] - cx) * FORCE_SCALE
        A[7, nv + 3 * c + 2] = (corners[c, 1] - cy) * FORCE_SCALE
    return True


@njit
def torque_rows(M, h, v, damping, JcT, tau_lo, tau_hi, D, d_lo, d_hi) -> None:
    """The motor torques as rows of x: ``tau_j = (D x)_j + h_j + damping_j v_j`` (the
    joint rows of the dynamics, ``M_j dv + h_j - (J_c^T f)_j``, plus the joint damping
    the motor must overcome); ``d_lo, d_hi`` (nj,) the range of ``D x`` (nj, n) that
    keeps ``tau`` in ``[tau_lo, tau_hi]`` (nj,) [N m] (Pinocchio joint order)."""
    nv = v.shape[0]
    nf = JcT.shape[1]
    for j in range(nv - 6):
        for a in range(nv):
            D[j, a] = M[6 + j, a]
        for col in range(nf):
            D[j, nv + col] = -FORCE_SCALE * JcT[6 + j, col]
        bias = h[6 + j] + damping[j] * v[6 + j]
        d_lo[j] = tau_lo[j] - bias
        d_hi[j] = tau_hi[j] - bias
