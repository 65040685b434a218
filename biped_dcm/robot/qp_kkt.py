"""The whole-body QP's KKT system on one active set, solved by its range space (compiled).

The QP (:mod:`biped_dcm.robot.qp_assembly` builds it), with ``x = [dv (nv,), f (3 per sole
corner, in units of FORCE_SCALE)]``::

    min 1/2 x^T H x + g^T x   s.t.  A x = b (8 rows),  P f_c <= 0 for every corner c,
                                   d_lo <= D x <= d_hi (one row per motor)

``H = blockdiag(H_dv, h_f I)``, ``g = [g_dv, 0]``; ``P`` the friction pyramid's rows
``(+-1, 0, -mu)``, ``(0, +-1, -mu)`` (they imply f_z >= 0), numbered 0 (+x), 1 (-x),
2 (+y), 3 (-y).

An active set here: per corner a bit mask of its active pyramid rows (bit r: row r), per
torque row 0 (free), 1 (at ``d_hi``) or -1 (at ``d_lo``). A corner with three active rows
is at the pyramid's apex, ``f_c = 0`` (any three of the four rows are independent; all
four are not, so a set never holds four): its three force unknowns are fixed to zero
instead of entering as rows, and the multiplier ``l`` of ``f_c = 0`` is split on the three
rows (:func:`apex_split`).

With ``L L^T = H_dv`` (Cholesky) and ``A'`` the equality rows, the active torque rows and
the active pyramid rows of the corners not at the apex, ``S = A' H^-1 A'^T`` ((8 + active
rows) square, SPD while the rows are independent) gives the multipliers, then x.

Plain loops, no BLAS/LAPACK, no fastmath (:mod:`biped_dcm.robot.nb_linalg`): the same
inputs give the same bits in every process.
"""

from __future__ import annotations

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.robot.nb_linalg import backward_substitute, cholesky, forward_substitute

__all__ = ["APEX", "apex_split", "factor", "popcount", "pyramid_row", "scratch", "solve_kkt"]

#: The number of active rows of a corner at the apex (f_c = 0).
APEX = 3


@njit
def pyramid_row(r: int, mu: float) -> tuple[float, float, float]:
    """Row r of the friction pyramid P (f_x, f_y, f_z coefficients)."""
    if r == 0:
        return 1.0, 0.0, -mu
    if r == 1:
        return -1.0, 0.0, -mu
    if r == 2:
        return 0.0, 1.0, -mu
    return 0.0, -1.0, -mu


@njit
def popcount(mask: int) -> int:
    """The number of active rows in a corner's bit mask."""
    return (mask & 1) + (mask >> 1 & 1) + (mask >> 2 & 1) + (mask >> 3 & 1)


@njit
def apex_split(lx: float, ly: float, lz: float, mu: float, mask: int, z: np.ndarray, c: int):
    """``z[4 c : 4 c + 4]``: the multiplier ``l`` (3,) of ``f_c = 0`` written on the three
    rows of ``mask``, ``P_m^T z_m = l`` (unique: the rows are independent), 0 on the fourth.

    With ``s = -l_z / mu``: leaving out -y, ``z = ((s - l_y + l_x)/2, (s - l_y - l_x)/2,
    l_y, 0)``, and likewise for the others. All are >= 0 exactly when ``l`` lies in the
    rows' cone (``l_z + mu (|l_x| + |l_y|) <= 0``) and the row left out is the right one
    (-y if ``l_y >= 0``, +y otherwise, or the same by x).
    """
    s = -lz / mu
    z[4 * c], z[4 * c + 1], z[4 * c + 2], z[4 * c + 3] = 0.0, 0.0, 0.0, 0.0
    if not mask & 8:
        z[4 * c], z[4 * c + 1], z[4 * c + 2] = 0.5 * (s - ly + lx), 0.5 * (s - ly - lx), ly
    elif not mask & 4:
        z[4 * c], z[4 * c + 1], z[4 * c + 3] = 0.5 * (s + ly + lx), 0.5 * (s + ly - lx), -ly
    elif not mask & 2:
        z[4 * c], z[4 * c + 2], z[4 * c + 3] = lx, 0.5 * (s - lx + ly), 0.5 * (s - lx - ly)
    else:
        z[4 * c + 1], z[4 * c + 2], z[4 * c + 3] = -lx, 0.5 * (s + lx + ly), 0.5 * (s + lx - ly)


@njit
def factor(Hd: np.ndarray, gd: np.ndarray, A: np.ndarray, L, Y6, u) -> bool:
    """What every solve on the tick's QP shares: ``L`` (nv, nv) the Cholesky factor of
    H_dv (lower triangle read), ``Y6 = L^-1 A_dv^T`` (nv, 6) of the dynamics rows and
    ``u = L^-1 g_dv`` (nv,); False if H_dv is not positive definite."""
    nv = Hd.shape[0]
    if not cholesky(Hd, nv, L):
        return False
    col = np.empty(nv)
    for i in range(6):
        for a in range(nv):
            col[a] = A[i, a]
        forward_substitute(L, nv, col)
        for a in range(nv):
            Y6[a, i] = col[a]
    for a in range(nv):
        u[a] = gd[a]
    forward_substitute(L, nv, u)
    return True


@njit
def scratch(nv: int, nc: int, nj: int):
    """The work arrays of :func:`solve_kkt` for ``nv`` velocities, ``nc`` corners and
    ``nj`` torque rows (allocated once for the solves of one tick): at most
    ``8 + nj + 4 nc`` active rows."""
    k = 8 + nj + 4 * nc
    nf = 3 * nc
    return (
        np.empty(4 * nc, np.int64),  # each active pyramid row's corner
        np.empty(4 * nc, np.int64),  # and row
        np.empty(nj, np.int64),  # each active torque row's index
        np.empty((nv, 6 + nj)),  # Yd: L^-1 E_dv^T of the dynamics and torque rows
        np.empty((k, nf)),  # B: the rows' force part
        np.empty(k),  # their right-hand side
        np.empty(nv),  # a column being substituted
        np.empty(k, np.int64),  # each row's column of Yd (-1: none)
        np.empty(nf, np.int64),  # the force columns of the corners not at the apex
        np.empty((k, k)),  # S (lower triangle)
        np.empty(k),  # the multipliers
        np.empty((k, k)),  # S's Cholesky factor
        np.empty(nv),  # L^-T (u + Yd lam)
        np.empty(3),  # an apex corner's multiplier
    )


@njit
def solve_kkt(
    L, Y6, u, A, b, D, d_lo, d_hi, masks, tstates, mu, hf, x, y, z, w, work
) -> bool:  # fmt: skip
    """The optimum of the QP with the active set's rows as equalities (inactive rows
    ignored) and its multipliers.

    Args:
        L, Y6, u: :func:`factor`'s.
        A, b, D, d_lo, d_hi: the equalities (8, n), (8,) (rows 6, 7 without a dv part)
            and the torque rows (nj, n) with their range (nj,).
        masks: (n_corners,) int64, each corner's active pyramid rows (at most three).
        tstates: (nj,) int64, each torque row's state (0 free, 1 at d_hi, -1 at d_lo).
        mu, hf: the pyramid's ``mu_p`` and the force block of H.
        x, y, z, w: outputs (n,), (8,), (4 n_corners,), (nj,): the solution and its
            multipliers, ``H x + g + A^T y + C^T z + D^T w = 0`` (C: the pyramid rows), 0
            on inactive rows; at an apex corner z is :func:`apex_split`'s.
        work: :func:`scratch`'s arrays for this problem's sizes.

    Returns:
        False (outputs undefined) if the rows are dependent (S not positive definite).

    The active rows, in this order: the 8 equalities, the active torque rows (as
    equalities at their bound), the active pyramid rows of the corners not at the apex.
    Only the dynamics and torque rows have a dv part; their columns of L^-1 E_dv^T are
    ``Yd``.
    """
    nv = L.shape[0]
    nc = masks.shape[0]
    nj = tstates.shape[0]
    nf = 3 * nc
    ns = 0
    for c in range(nc):
        if popcount(masks[c]) != APEX:
            ns += popcount(masks[c])
    nt = 0
    for j in range(nj):
        if tstates[j] != 0:
            nt += 1
    k = 8 + nt + ns
    slide_c, slide_r, torque_j, Yd, B, rhs, col, dvcol, loaded, S, lam, Ls, t_dv, lc = work
    for i in range(6):
        for a in range(nv):
            Yd[a, i] = Y6[a, i]
    # B: the constraint rows' force part (k, nf), zero on apex corners' columns.
    for i in range(k):
        rhs[i] = 0.0
        for cc in range(nf):
            B[i, cc] = 0.0
    for i in range(8):
        rhs[i] = b[i]
    t = 0
    for j in range(nj):
        if tstates[j] == 0:
            continue
        torque_j[t] = j
        for a in range(nv):
            col[a] = D[j, a]
        forward_substitute(L, nv, col)
        for a in range(nv):
            Yd[a, 6 + t] = col[a]
        rhs[8 + t] = d_hi[j] if tstates[j] > 0 else d_lo[j]
        t += 1
    s = 0
    for c in range(nc):
        if popcount(masks[c]) == APEX:
            continue
        for i in range(8):
            for jj in range(3):
                B[i, 3 * c + jj] = A[i, nv + 3 * c + jj]
        for i in range(nt):
            for jj in range(3):
                B[8 + i, 3 * c + jj] = D[torque_j[i], nv + 3 * c + jj]
        for r in range(4):
            if masks[c] >> r & 1:
                px, py, pz = pyramid_row(r, mu)
                B[8 + nt + s, 3 * c] = px
                B[8 + nt + s, 3 * c + 1] = py
                B[8 + nt + s, 3 * c + 2] = pz
                slide_c[s] = c
                slide_r[s] = r
                s += 1
    # The column of Yd of each active row (-1: no dv part).
    for i in range(k):
        dvcol[i] = -1
    for i in range(6):
        dvcol[i] = i
    for i in range(nt):
        dvcol[8 + i] = 6 + i
    # The force columns a row can be nonzero on: a pyramid row its corner's three, the
    # others those of every corner not at the apex (the sums below skip exact zeros only,
    # so they equal the sums over all columns bit for bit).
    n_loaded = 0
    for c in range(nc):
        if popcount(masks[c]) != APEX:
            for jj in range(3):
                loaded[n_loaded] = 3 * c + jj
                n_loaded += 1
    inv_hf = 1.0 / hf
    for i in range(k):
        for j in range(i + 1):
            acc = 0.0
            if dvcol[i] >= 0 and dvcol[j] >= 0:
                ci, cj = dvcol[i], dvcol[j]
                for a in range(nv):
                    acc += Yd[a, ci] * Yd[a, cj]
            tt = 0.0
            if i >= 8 + nt:
                c0 = 3 * slide_c[i - 8 - nt]
                for cc in range(c0, c0 + 3):
                    tt += B[i, cc] * B[j, cc]
            else:
                for m in range(n_loaded):
                    tt += B[i, loaded[m]] * B[j, loaded[m]]
            S[i, j] = acc + inv_hf * tt
    for i in range(k):
        r_i = rhs[i]
        if dvcol[i] >= 0:
            ci = dvcol[i]
            for a in range(nv):
                r_i += Yd[a, ci] * u[a]
        lam[i] = -r_i
    if not cholesky(S, k, Ls):
        return False
    forward_substitute(Ls, k, lam)
    backward_substitute(Ls, k, lam)
    # x = -H^-1 (g + E^T lam): dv = -L^-T (u + Yd lam_dv), f = -B^T lam / h_f.
    for a in range(nv):
        acc = u[a]
        for i in range(6):
            acc += Yd[a, i] * lam[i]
        for i in range(nt):
            acc += Yd[a, 6 + i] * lam[8 + i]
        t_dv[a] = acc
    backward_substitute(L, nv, t_dv)
    for a in range(nv):
        x[a] = -t_dv[a]
    for cc in range(nf):
        acc = 0.0
        for i in range(8 + nt):
            acc += B[i, cc] * lam[i]
        for i in range(ns):
            if slide_c[i] == cc // 3:
                acc += B[8 + nt + i, cc] * lam[8 + nt + i]
        x[nv + cc] = -inv_hf * acc
    for i in range(8):
        y[i] = lam[i]
    z[:] = 0.0
    for i in range(ns):
        z[4 * slide_c[i] + slide_r[i]] = lam[8 + nt + i]
    w[:] = 0.0
    for i in range(nt):
        w[torque_j[i]] = lam[8 + i]
    for c in range(nc):
        if popcount(masks[c]) != APEX:
            continue
        # The multiplier of f_c = 0 (stationarity in the corner's unknowns at x_c = 0, no
        # linear force cost): l_c = -(A^T y + D^T w)_c.
        for jj in range(3):
            acc = 0.0
            for i in range(8):
                acc += A[i, nv + 3 * c + jj] * lam[i]
            for i in range(nt):
                acc += D[torque_j[i], nv + 3 * c + jj] * lam[8 + i]
            lc[jj] = -acc
        apex_split(lc[0], lc[1], lc[2], mu, masks[c], z, c)
    return True
