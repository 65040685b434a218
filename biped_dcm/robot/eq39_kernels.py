"""The eq. (39) step of the IK, compiled: the update of both legs' joints from the limb
kinematics and the residual (:func:`eq39_into`), with its two damped 6 x 6 solves
(:mod:`biped_dcm.robot.nb_linalg`). :mod:`biped_dcm.robot.ik_kernels` calls it once per
iteration; its readable reference is :func:`~biped_dcm.robot.eq39.eq39_step` (numpy,
LAPACK), which the tests compare it with. Plain loops, no BLAS, no ``fastmath``.
"""

from __future__ import annotations

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.robot.layout import F64, record
from biped_dcm.robot.nb_linalg import SOLVE_WORK, damped_solve_into

__all__ = ["EQ39_WORK", "eq39_into"]

#: Scratch of :func:`eq39_into`.
EQ39_WORK = record(
    ("rhs", F64, (6, 7)),  # [dx2, X21 J1]
    ("y", F64, (6, 7)),  # J2^-1 rhs = [a, B]
    ("a1", F64, (6, 6)),  # [J_t; -J_w1]
    ("b1", F64, (6, 1)),  # [dc_t; e_o]
    ("x1", F64, (6, 1)),  # dq1
    ("solve", SOLVE_WORK),
)


@njit
def eq39_into(
    J1: np.ndarray,
    J2: np.ndarray,
    Jc1: np.ndarray,
    Jc2: np.ndarray,
    com: np.ndarray,
    r1: np.ndarray,
    r2: np.ndarray,
    e: np.ndarray,
    threshold: float,
    max_damping: float,
    dq: np.ndarray,
    work,
) -> None:
    """The eq. (39) update ``dq = [dq1, dq2]`` (12,) [rad]: :func:`~biped_dcm.robot.eq39.eq39_step`.

    Same arguments as the reference (the :class:`~biped_dcm.robot.eq39.LimbKinematics`
    fields, one frame); ``work``: an :data:`EQ39_WORK` record.
    """
    rhs, Y, A1, b1, x1 = work.rhs, work.y, work.a1, work.b1, work.x1
    # rhs = [dx2, X21 J1], X21 J1 = [J_v1 + [r1 - r2]x J_w1; J_w1] (eq. 26).
    d0, d1, d2 = r1[0] - r2[0], r1[1] - r2[1], r1[2] - r2[2]
    for i in range(6):
        rhs[i, 0] = e[6 + i]
    for j in range(6):
        w0, w1, w2 = J1[3, j], J1[4, j], J1[5, j]
        rhs[0, j + 1] = J1[0, j] + (d1 * w2 - d2 * w1)
        rhs[1, j + 1] = J1[1, j] + (d2 * w0 - d0 * w2)
        rhs[2, j + 1] = J1[2, j] + (d0 * w1 - d1 * w0)
        rhs[3, j + 1] = w0
        rhs[4, j + 1] = w1
        rhs[5, j + 1] = w2
    damped_solve_into(J2, rhs, Y, threshold, max_damping, work.solve)  # [a, B]
    # J_t = [c - r1]x J_w1 - J_v1 + J_c1 + J_c2 B, and b1 = [dc - J_c2 a; e_o].
    c0, c1, c2 = com[0] - r1[0], com[1] - r1[1], com[2] - r1[2]
    for j in range(6):
        w0, w1, w2 = J1[3, j], J1[4, j], J1[5, j]
        # ([c - r1]x J_w1)[:, j] = (c - r1) x J_w1[:, j]
        A1[0, j] = c1 * w2 - c2 * w1
        A1[1, j] = c2 * w0 - c0 * w2
        A1[2, j] = c0 * w1 - c1 * w0
        for i in range(3):
            acc = 0.0
            for k in range(6):
                acc += Jc2[i, k] * Y[k, j + 1]
            A1[i, j] = ((A1[i, j] - J1[i, j]) + Jc1[i, j]) + acc
        A1[3, j] = -w0
        A1[4, j] = -w1
        A1[5, j] = -w2
    for i in range(3):
        acc = 0.0
        for k in range(6):
            acc += Jc2[i, k] * Y[k, 0]
        b1[i, 0] = e[3 + i] - acc
        b1[3 + i, 0] = e[i]
    damped_solve_into(A1, b1, x1, threshold, max_damping, work.solve)
    for i in range(6):
        dq[i] = x1[i, 0]
    for i in range(6):
        acc = 0.0
        for k in range(6):
            acc += Y[i, k + 1] * x1[k, 0]
        dq[6 + i] = Y[i, 0] + acc
