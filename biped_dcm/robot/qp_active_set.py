"""The whole-body QP's optimum by an active-set iteration (compiled), warm-started from a
guessed active set (last tick's), its last phase Goldfarb and Idnani's dual method.

The QP and its KKT solve on one active set: :mod:`biped_dcm.robot.qp_kkt`. The active set
is passed in and out as *states*: per corner *free* (0: no pyramid row active), *sliding*
(a bit mask of the active rows, f_z > 0) or *unloaded* (-1: f_c = 0, the pyramid's apex,
where its four rows are linearly dependent; three of them stand for it); per torque row
0 free, 1 at ``d_hi``, -1 at ``d_lo``.

:func:`solve_from_states` finds the optimum's active set in three phases, each step a
fresh solve of the equality-constrained problem on a set by
:func:`~biped_dcm.robot.qp_kkt.solve_kkt` (cheap: 8 + a few rows):

0. Solve on the guessed set. It is the optimum when that solution is primal feasible
   (every inactive pyramid row within TOLERANCE, every free torque row within
   TORQUE_TOLERANCE of its range) and dual feasible (every active row's multiplier
   >= -TOLERANCE, a torque row's of its bound's sign): 0 steps. While it is primal
   infeasible, up to GUESSES corrections: every violated row added at once (a corner
   pulled below f_z = 0, or reaching three rows, to the apex), every row with a negative
   multiplier released. On a walk's noisy state the contact's set changes on most
   ticks, by a few rows at a time, and these corrections find most of them.
1. While some active row's multiplier is negative, release those rows and solve again
   (the set shrinks: this ends). The point is now dual feasible.
2. Goldfarb and Idnani's dual method (1983): add the most violated inactive row p (each
   violation in units of its tolerance). Solve on the set with p; along the segment from
   the current point (p's multiplier 0) to that solution, x and the multipliers are
   affine (the solution of an equality-constrained QP is affine in its right-hand side),
   so the first active row whose multiplier would turn negative is released where it
   reaches 0 (a partial step) and the set with p is solved again from there; a full step
   reaches p's bound. Repeat until no row is violated. Every point is dual feasible and
   the dual objective rises with each step (strictly, but for a zero-length partial
   step at a degenerate point), so no set repeats and the phase ends.

A guess or correction whose rows are dependent (S singular) is replaced by the set of no
active row, which never is (the 8 equality rows are independent).

The iteration is bounded all the same (MAX_STEPS solves after the first; the walks need
at most ~25, most ticks 0-3): beyond it, or when a step's rows are dependent (S
singular; at the apex the fourth row is never violated, f_c being exactly 0 there), the
caller falls back to another solver. The optimum is unique (strictly convex QP) and is
always the result of a full solve on its set, so it does not depend on the path to that
set: the same set gives the same bits whichever phase found it.

Plain loops, no BLAS/LAPACK, no fastmath (:mod:`biped_dcm.robot.nb_linalg`): the same
inputs give the same bits in every process.
"""

from __future__ import annotations

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.robot.qp_kkt import (
    APEX,
    apex_split,
    factor,
    popcount,
    pyramid_row,
    scratch,
    solve_kkt,
)

__all__ = [
    "AT_TORQUE_LIMIT",
    "MAX_STEPS",
    "TOLERANCE",
    "TORQUE_TOLERANCE",
    "UNLOADED",
    "UNLOADED_STATE",
    "learn_states",
    "solve_from_states",
    "solve_on_states",
]

#: Tolerance of the optimality checks (QP units: accelerations, forces / FORCE_SCALE).
TOLERANCE = 1e-9
#: A corner whose solved f_z is below this (QP units) is taken as unloaded by learn_states.
UNLOADED = 1e-7
UNLOADED_STATE = -1
#: Tolerance of the torque rows' feasibility [N m] (they are in N m, not QP units).
TORQUE_TOLERANCE = 1e-7
#: A torque row within this of its bound [N m] is taken as active by learn_states.
AT_TORQUE_LIMIT = 1e-7
#: Solves allowed to one call of solve_from_states after its first: most ticks of a
#: walk need 0-3, the walks at most ~25, a push's landing once 47; a solve costs ~2 us,
#: the fallback solver ~80 of them.
MAX_STEPS = 64
#: Corrections of the guess tried (every violated row added, every negative multiplier's
#: row released at once) before the dual iteration: most ticks' sets are found so.
GUESSES = 3


@njit
def _normalised(state: int) -> int:
    """Both rows of an axis active means f_z = 0: the corner is unloaded."""
    if state == UNLOADED_STATE:
        return state
    if (state & 3) == 3 or (state & 12) == 12:
        return UNLOADED_STATE
    return state


@njit
def _start(states, tstates, masks, ts) -> None:
    """Row masks and torque states of the guess (an unloaded corner: rows +x, -x, +y)."""
    for c in range(states.shape[0]):
        s = _normalised(states[c])
        masks[c] = 7 if s == UNLOADED_STATE else s
    for j in range(tstates.shape[0]):
        ts[j] = tstates[j]


@njit
def _orient_apex(masks, z, mu) -> None:
    """At each apex corner, the three rows whose split of l is non-negative if l lies in
    the cone: leave out -y if l_y >= 0, else +y (z rewritten, the solution unchanged)."""
    for c in range(masks.shape[0]):
        if popcount(masks[c]) != APEX:
            continue
        lx, ly, lz = 0.0, 0.0, 0.0
        for r in range(4):
            px, py, pz = pyramid_row(r, mu)
            lx += px * z[4 * c + r]
            ly += py * z[4 * c + r]
            lz += pz * z[4 * c + r]
        masks[c] = 7 if ly >= 0.0 else 11
        apex_split(lx, ly, lz, mu, masks[c], z, c)


@njit
def _release_negative(masks, ts, z, w) -> bool:
    """Release every active row whose multiplier is below -TOLERANCE (torque rows: of the
    sign that pulls x beyond their bound); True if any was."""
    released = False
    for c in range(masks.shape[0]):
        for r in range(4):
            if masks[c] >> r & 1 and z[4 * c + r] < -TOLERANCE:
                masks[c] &= ~(1 << r)
                released = True
    for j in range(ts.shape[0]):
        if ts[j] != 0 and w[j] * ts[j] < -TOLERANCE:
            ts[j] = 0
            released = True
    return released


@njit
def _most_violated(x, nv, D, d_lo, d_hi, masks, ts, mu) -> tuple[int, int]:
    """The inactive row most beyond its bound, in units of its tolerance: ``(c, r)`` a
    pyramid row (r 0-3), ``(j, 4)`` torque row j above d_hi, ``(j, 5)`` below d_lo, or
    ``(-1, -1)`` if none is beyond its tolerance."""
    best, bi, br = 1.0, -1, -1
    for c in range(masks.shape[0]):
        if popcount(masks[c]) == APEX:
            continue
        fx, fy, fz = x[nv + 3 * c], x[nv + 3 * c + 1], x[nv + 3 * c + 2]
        for r in range(4):
            if masks[c] >> r & 1:
                continue
            px, py, pz = pyramid_row(r, mu)
            v = (px * fx + py * fy + pz * fz) / TOLERANCE
            if v > best:
                best, bi, br = v, c, r
    for j in range(ts.shape[0]):
        if ts[j] != 0:
            continue
        acc = 0.0
        for a in range(D.shape[1]):
            acc += D[j, a] * x[a]
        if (acc - d_hi[j]) / TORQUE_TOLERANCE > best:
            best, bi, br = (acc - d_hi[j]) / TORQUE_TOLERANCE, j, 4
        elif (d_lo[j] - acc) / TORQUE_TOLERANCE > best:
            best, bi, br = (d_lo[j] - acc) / TORQUE_TOLERANCE, j, 5
    return bi, br


@njit
def _correct(x, nv, D, d_lo, d_hi, masks, ts, z, w, mu) -> bool:
    """One guess of the next set from a primal and dual infeasible point: every violated
    row added (a corner pulled below f_z = 0, or with three rows, to the apex), every
    row with a negative multiplier released; True if the set changed."""
    changed = _release_negative(masks, ts, z, w)
    for c in range(masks.shape[0]):
        if popcount(masks[c]) == APEX:
            continue
        fx, fy, fz = x[nv + 3 * c], x[nv + 3 * c + 1], x[nv + 3 * c + 2]
        new = masks[c]
        for r in range(4):
            px, py, pz = pyramid_row(r, mu)
            if px * fx + py * fy + pz * fz > TOLERANCE:
                new |= 1 << r
        if fz < 0.0 or popcount(new) >= APEX:
            new = 7
        if new != masks[c]:
            masks[c] = new
            changed = True
    for j in range(ts.shape[0]):
        if ts[j] != 0:
            continue
        acc = 0.0
        for a in range(D.shape[1]):
            acc += D[j, a] * x[a]
        if acc > d_hi[j] + TORQUE_TOLERANCE:
            ts[j] = 1
            changed = True
        elif acc < d_lo[j] - TORQUE_TOLERANCE:
            ts[j] = -1
            changed = True
    return changed


@njit
def _ratio(masks, ts, z0, w0, z1, w1, pc, pr) -> tuple[float, int, int]:
    """The partial step ``(t, c, r)`` of the segment from multipliers (z0, w0) to (z1, w1):
    the first active row but p = (pc, pr) whose multiplier reaches 0 at ``t < 1``
    (``r`` 4: torque row c), or ``(1.0, -1, -1)`` if none does (a full step)."""
    t, dc, dr = 1.0, -1, -1
    for c in range(masks.shape[0]):
        for r in range(4):
            if not masks[c] >> r & 1 or (c == pc and r == pr):
                continue
            m0, m1 = max(z0[4 * c + r], 0.0), z1[4 * c + r]
            if m1 < -TOLERANCE and m0 / (m0 - m1) < t:
                t, dc, dr = m0 / (m0 - m1), c, r
    for j in range(ts.shape[0]):
        if ts[j] == 0 or (j == pc and pr >= 4):
            continue
        m0, m1 = max(w0[j] * ts[j], 0.0), w1[j] * ts[j]
        if m1 < -TOLERANCE and m0 / (m0 - m1) < t:
            t, dc, dr = m0 / (m0 - m1), j, 4
    return t, dc, dr


@njit
def _store(masks, ts, states, tstates) -> None:
    """The active set back as states (three rows or an axis' two: unloaded)."""
    for c in range(masks.shape[0]):
        states[c] = _normalised(masks[c])
    for j in range(ts.shape[0]):
        tstates[j] = ts[j]


@njit
def solve_from_states(
    Hd, gd, A, b, D, d_lo, d_hi, states, tstates, mu, hf, x, y, z, w, max_steps
) -> int:  # fmt: skip
    """The QP's optimum by the dual active-set iteration (module docstring) from the
    corner ``states`` and torque ``tstates``.

    Args:
        Hd, gd: the acceleration block of H (nv, nv) (its lower triangle is read) and of
            g (nv,); the force block of H is ``hf I``, the force part of g zero.
        A, b: the equalities (8, n), (8,); their rows 6, 7 have no dv part.
        D, d_lo, d_hi: the torque rows (nj, n) and their range (nj,), (nj,):
            ``d_lo <= D x <= d_hi`` (nj = 0: no torque limits; +-inf: that row unbounded).
        states: the corner states (n_corners,) int64: the guess in, the optimum's out.
        tstates: the torque rows' states (nj,) int64 (0 free, 1 at d_hi, -1 at d_lo),
            likewise.
        mu: the pyramid's ``mu_p``. hf: the force block of H.
        x, y, z, w: outputs (n,), (8,), (4 n_corners,), (nj,): the optimum and its
            multipliers in the convention ``H x + g + A^T y + C^T z + D^T w = 0`` (C: the
            pyramid rows; w >= 0 at an upper bound, <= 0 at a lower one, 0 if free); at an
            unloaded corner z is one non-negative split of its multiplier on three rows.
        max_steps: solves allowed after the first.

    Returns:
        The number of solves after the first (0: the guess was the optimum), or -1 if
        not solved within ``max_steps`` solves, a step's rows were dependent or H_dv is
        not positive definite (then the outputs and the states are undefined).
    """
    nv = Hd.shape[0]
    nc = states.shape[0]
    nj = tstates.shape[0]
    L = np.empty((nv, nv))
    Y6 = np.empty((nv, 6))
    u = np.empty(nv)
    if not factor(Hd, gd, A, L, Y6, u):
        return -1
    masks = np.empty(nc, np.int64)
    ts = np.empty(nj, np.int64)
    work = scratch(nv, nc, nj)
    _start(states, tstates, masks, ts)
    # 0. The guess, then up to GUESSES corrections of it while it is primal infeasible.
    steps = 0
    while True:
        if not solve_kkt(L, Y6, u, A, b, D, d_lo, d_hi, masks, ts, mu, hf, x, y, z, w, work):
            # dependent rows (a correction, a guess_active_set): from no active row
            masks[:] = 0
            ts[:] = 0
            steps += 1
            if steps > max_steps:
                return -1
            if not solve_kkt(L, Y6, u, A, b, D, d_lo, d_hi, masks, ts, mu, hf, x, y, z, w, work):
                return -1
            break
        _orient_apex(masks, z, mu)
        if steps >= GUESSES or _most_violated(x, nv, D, d_lo, d_hi, masks, ts, mu)[0] < 0:
            break
        if not _correct(x, nv, D, d_lo, d_hi, masks, ts, z, w, mu):
            break
        steps += 1
        if steps > max_steps:
            return -1
    # 1. Dual feasibility: release the rows with negative multipliers until none has.
    while _release_negative(masks, ts, z, w):
        steps += 1
        if steps > max_steps:
            return -1
        if not solve_kkt(L, Y6, u, A, b, D, d_lo, d_hi, masks, ts, mu, hf, x, y, z, w, work):
            return -1
    # 2. Goldfarb-Idnani: add the most violated row, releasing rows on the way.
    x1, y1, z1, w1 = np.empty_like(x), np.empty_like(y), np.empty_like(z), np.empty_like(w)
    while True:
        pc, pr = _most_violated(x, nv, D, d_lo, d_hi, masks, ts, mu)
        if pc < 0:
            break
        if pr < 4:
            masks[pc] |= 1 << pr
        else:
            ts[pc] = 1 if pr == 4 else -1
        while True:
            steps += 1
            if steps > max_steps:
                return -1
            if not solve_kkt(
                L, Y6, u, A, b, D, d_lo, d_hi, masks, ts, mu, hf, x1, y1, z1, w1, work
            ):
                return -1
            t, dc, dr = _ratio(masks, ts, z, w, z1, w1, pc, pr)
            if dc < 0:
                x[:] = x1
                y[:] = y1
                z[:] = z1
                w[:] = w1
                break
            # Partial step to where row (dc, dr)'s multiplier reaches 0; release it.
            for i in range(x.shape[0]):
                x[i] += t * (x1[i] - x[i])
            for i in range(8):
                y[i] += t * (y1[i] - y[i])
            for i in range(z.shape[0]):
                z[i] += t * (z1[i] - z[i])
            for i in range(nj):
                w[i] += t * (w1[i] - w[i])
            if dr < 4:
                masks[dc] &= ~(1 << dr)
                z[4 * dc + dr] = 0.0
            else:
                ts[dc] = 0
                w[dc] = 0.0
    _store(masks, ts, states, tstates)
    return steps


@njit
def solve_on_states(
    Hd, gd, A, b, D, d_lo, d_hi, states, tstates, mu, hf, x, y, z, w
) -> bool:  # fmt: skip
    """The solution on exactly the active set of ``states``, ``tstates`` if it is the
    optimum (True: x, y, z, w written as :func:`solve_from_states`'s, the states
    normalised); False otherwise. Arguments as :func:`solve_from_states`'s."""
    ss, tt = states.copy(), tstates.copy()
    if solve_from_states(Hd, gd, A, b, D, d_lo, d_hi, ss, tt, mu, hf, x, y, z, w, 0) != 0:
        return False
    states[:] = ss
    tstates[:] = tt
    return True


@njit
def learn_states(
    x: np.ndarray,
    nv: int,
    mu: float,
    states: np.ndarray,
    D: np.ndarray,
    d_lo: np.ndarray,
    d_hi: np.ndarray,
    tstates: np.ndarray,
) -> None:
    """The corner states (n_corners,) and torque states (nj,) of a solution x (n,), for
    the next guess."""
    nc = states.shape[0]
    for c in range(nc):
        fx, fy, fz = x[nv + 3 * c], x[nv + 3 * c + 1], x[nv + 3 * c + 2]
        if fz < UNLOADED:
            states[c] = UNLOADED_STATE
            continue
        s = 0
        for r in range(4):
            px, py, pz = pyramid_row(r, mu)
            if px * fx + py * fy + pz * fz > -UNLOADED:
                s |= 1 << r
        states[c] = _normalised(s)
    for j in range(D.shape[0]):
        acc = 0.0
        for a in range(D.shape[1]):
            acc += D[j, a] * x[a]
        if acc > d_hi[j] - AT_TORQUE_LIMIT:
            tstates[j] = 1
        elif acc < d_lo[j] + AT_TORQUE_LIMIT:
            tstates[j] = -1
        else:
            tstates[j] = 0
