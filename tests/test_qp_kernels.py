"""The compiled whole-body QP kernels (biped_dcm.robot.qp_kernels), checked independently.

- the active-set solve against quadprog (Goldfarb-Idnani, another algorithm) and against
  a dense numpy solve of the same KKT system, on random problems of the QP's structure;
- the KKT conditions (stationarity, primal and dual feasibility, complementarity) of what
  it returns;
- a degenerate optimum built by hand (a corner at the pyramid's apex, one sliding) found
  from a stale guess by the active-set iteration and through the fallback route
  (quadprog, learn, exact re-solve); more of the iteration in test_qp_active_set.py;
- the CoP clamp against :class:`biped_dcm.support.SupportPolygon`;
- bit-identical results for inputs at different memory addresses;
- the frame Jacobians and classical accelerations gathered in the kernel against
  Pinocchio's own functions, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import quadprog

from biped_dcm.robot import qp_kernels as kern
from biped_dcm.support import SupportPolygon

NV = 18
MU = 0.7 / np.sqrt(2.0)
HF = 0.1  # force_weight 1e-5 x FORCE_SCALE^2
ROWS = np.array([[1.0, 0.0, -MU], [-1.0, 0.0, -MU], [0.0, 1.0, -MU], [0.0, -1.0, -MU]])


def pyramid(nc: int) -> np.ndarray:
    """C (4 nc, n): the friction pyramid rows, C x <= 0."""
    C = np.zeros((4 * nc, NV + 3 * nc))
    for c in range(nc):
        C[4 * c : 4 * c + 4, NV + 3 * c : NV + 3 * c + 3] = ROWS
    return C


def random_qp(rng: np.random.Generator, nc: int):
    """H_dv (SPD, condition up to ~1e4 like the WBC's), g_dv, and equalities shaped like
    the WBC's: rows 0-5 the base wrench of point forces at random corner offsets r_c
    (columns -[I; [r_c]x]) against a random dv coupling, with gravity to carry
    (b_z < 0); rows 6, 7 the CoP at a random point p inside the corners,
    sum f_z,c (r_c - p) = 0."""
    n = NV + 3 * nc
    Q = rng.normal(size=(NV, NV))
    Hd = Q @ Q.T * 10.0 ** rng.uniform(-1, 1) + np.diag(10.0 ** rng.uniform(-1, 3, NV))
    gd = rng.normal(0.0, 30.0, NV)
    A = np.zeros((8, n))
    A[:6, :NV] = rng.normal(0.0, 0.03, (6, NV))
    r = np.column_stack([rng.uniform(-0.3, 0.3, (nc, 2)), rng.uniform(-0.01, 0.01, nc)])
    for c in range(nc):
        skew = np.array([[0, -r[c, 2], r[c, 1]], [r[c, 2], 0, -r[c, 0]], [-r[c, 1], r[c, 0], 0]])
        A[:6, NV + 3 * c : NV + 3 * c + 3] = -np.vstack([np.eye(3), skew])
    w = rng.dirichlet(np.ones(nc))
    p = w @ r[:, :2]
    A[6, NV + 2 :: 3] = r[:, 0] - p[0]
    A[7, NV + 2 :: 3] = r[:, 1] - p[1]
    b = np.zeros(8)
    b[:6] = rng.normal(0.0, 1.0, 6)
    b[2] = -rng.uniform(3.0, 8.0)
    return Hd, gd, A, b


def dense(Hd, gd, nc):
    H = np.zeros((NV + 3 * nc, NV + 3 * nc))
    H[:NV, :NV] = Hd
    H[NV:, NV:] = HF * np.eye(3 * nc)
    g = np.zeros(NV + 3 * nc)
    g[:NV] = gd
    return H, g


def no_torque_rows(nc: int):
    """(D, d_lo, d_hi) with no rows: a problem without torque limits."""
    return np.zeros((0, NV + 3 * nc)), np.zeros(0), np.zeros(0)


def torque_rows(rng, Hd, gd, A, b, nc, nj: int = 12):
    """Torque rows shaped like the WBC's (``D = [M_j, -J_j^T]``: a dense dv part and the
    corner forces' moments) with ranges around the unlimited optimum x0, about a third of
    them cutting through it (so that they bind), the rest loose; all ranges contain
    D x0's neighbourhood on one side, so the problem stays feasible (the dynamics and
    torque rows together fix dv for any forces)."""
    D = np.zeros((nj, NV + 3 * nc))
    D[:, :NV] = rng.normal(0.0, 0.3, (nj, NV))
    D[:, NV:] = rng.normal(0.0, 0.3, (nj, 3 * nc))
    t0 = D @ by_quadprog(Hd, gd, A, b, nc)
    spread = np.abs(t0).max()
    hi = t0 + spread * rng.uniform(0.05, 1.0, nj)
    lo = t0 - spread * rng.uniform(0.05, 1.0, nj)
    binding = rng.permutation(nj)[: nj // 3]
    for j in binding:
        # the range moves past x0 by a random part of its width, on a random side
        cut = rng.uniform(0.1, 0.5) * (hi[j] - lo[j])
        if rng.random() < 0.5:
            hi[j], lo[j] = t0[j] - cut, lo[j] - 2.0 * cut
        else:
            lo[j], hi[j] = t0[j] + cut, hi[j] + 2.0 * cut
    return D, lo, hi


def by_quadprog(Hd, gd, A, b, nc, T=None) -> np.ndarray:
    """The optimum by quadprog (min 1/2 x^T G x - a^T x, C^T x >= b, meq first equal),
    with the torque rows ``T = (D, d_lo, d_hi)`` if given."""
    H, g = dense(Hd, gd, nc)
    D, lo, hi = no_torque_rows(nc) if T is None else T
    C = np.hstack([A.T, -pyramid(nc).T, -D.T, D.T])
    bq = np.concatenate([b, np.zeros(4 * nc), -hi, lo])
    return quadprog.solve_qp(H, -g, C, bq, 8)[0]


def kkt_on_states(Hd, gd, A, b, states, nc, T=None, tstates=None) -> np.ndarray:
    """x of the KKT system of the states (unloaded corners fixed to 0, active rows as
    equalities, active torque rows at their bound), by one dense numpy solve: the
    reference the kernel replaces."""
    H, g = dense(Hd, gd, nc)
    n = len(g)
    C = pyramid(nc)
    D, lo, hi = no_torque_rows(nc) if T is None else T
    tstates = np.zeros(len(lo), np.int64) if tstates is None else tstates
    fixed = [NV + 3 * c + j for c in range(nc) if states[c] == -1 for j in range(3)]
    active = [
        4 * c + r for c in range(nc) if states[c] != -1 for r in range(4) if states[c] >> r & 1
    ]
    at = np.flatnonzero(tstates)
    E = np.vstack([A, D[at], C[active], np.eye(n)[fixed]])
    bound = np.where(tstates[at] > 0, hi[at], lo[at])
    rhs_e = np.concatenate([b, bound, np.zeros(len(active) + len(fixed))])
    m = E.shape[0]
    K = np.block([[H, E.T], [E, np.zeros((m, m))]])
    return np.linalg.solve(K, np.concatenate([-g, rhs_e]))[:n]


def solve_limited(Hd, gd, A, b, nc, T=None, states=None, tstates=None):
    """The kernel's answer ``(ok, x, y, z, w, states, tstates)`` from ``states`` and
    ``tstates`` (default: the optimum's, learnt from quadprog)."""
    D, lo, hi = no_torque_rows(nc) if T is None else T
    x, y, z, w = np.zeros(NV + 3 * nc), np.zeros(8), np.zeros(4 * nc), np.zeros(len(lo))
    if states is None or tstates is None:
        learnt, tlearnt = np.zeros(nc, np.int64), np.zeros(len(lo), np.int64)
        kern.learn_states(by_quadprog(Hd, gd, A, b, nc, T), NV, MU, learnt, D, lo, hi, tlearnt)
        states = learnt if states is None else states
        tstates = tlearnt if tstates is None else tstates
    ok = kern.solve_on_states(Hd, gd, A, b, D, lo, hi, states, tstates, MU, HF, x, y, z, w)
    return ok, x, y, z, w, states, tstates


def solve_fresh(Hd, gd, A, b, nc, states=None):
    """The kernel's answer from ``states`` (default: the optimum's, learnt from quadprog),
    without torque rows."""
    ok, x, y, z, _, states, _ = solve_limited(Hd, gd, A, b, nc, states=states)
    return ok, x, y, z, states


@pytest.mark.parametrize("nc", [4, 8])
def test_active_set_solve_matches_quadprog_and_the_dense_kkt(nc):
    """On random problems of the WBC's structure, the kernel solve on the optimum's active
    set (learnt from quadprog) is accepted and equals quadprog's optimum and a dense numpy
    KKT solve on the same set to 1e-9 (relative to the solution's size)."""
    rng = np.random.default_rng(10 + nc)
    n_active = 0
    for _ in range(40):
        Hd, gd, A, b = random_qp(rng, nc)
        ok, x, _, _, states = solve_fresh(Hd, gd, A, b, nc)
        assert ok
        scale = np.abs(x).max()
        np.testing.assert_allclose(x, by_quadprog(Hd, gd, A, b, nc), atol=1e-9 * scale)
        np.testing.assert_allclose(x, kkt_on_states(Hd, gd, A, b, states, nc), atol=1e-9 * scale)
        n_active += int(np.count_nonzero(states))
    assert n_active > 20, "the random problems should exercise active pyramid rows"


@pytest.mark.parametrize("nc", [4, 8])
def test_kkt_conditions_hold(nc):
    """x, y, z returned: H x + g + A^T y + C^T z = 0, A x = b, C x <= 0, z >= 0 and
    z_i (C x)_i = 0 (1e-8 relative)."""
    rng = np.random.default_rng(20 + nc)
    C = pyramid(nc)
    for _ in range(20):
        Hd, gd, A, b = random_qp(rng, nc)
        ok, x, y, z, _ = solve_fresh(Hd, gd, A, b, nc)
        assert ok
        H, g = dense(Hd, gd, nc)
        grad = H @ x + g
        tol = 1e-8 * max(np.abs(grad).max(), np.abs(g).max())
        np.testing.assert_allclose(grad + A.T @ y + C.T @ z, 0.0, atol=tol)
        np.testing.assert_allclose(A @ x, b, atol=1e-8 * np.abs(b).max())
        assert np.all(C @ x <= 1e-9)
        assert np.all(z >= -1e-9)
        assert np.all(np.abs(z * (C @ x)) <= 1e-8 * (1.0 + np.abs(z).max()))


@pytest.mark.parametrize("nc", [4, 8])
def test_torque_limited_solve_matches_quadprog_and_the_dense_kkt(nc):
    """With torque rows that bind (ranges cut through the unlimited optimum), the kernel on
    the optimum's active set (learnt from quadprog) is accepted, equals quadprog's optimum
    and the dense KKT solve to 1e-9, keeps every torque row in its range, and its torque
    multipliers have the sign of their bound (>= 0 upper, <= 0 lower, 0 if free)."""
    rng = np.random.default_rng(30 + nc)
    n_bound = 0
    for _ in range(30):
        Hd, gd, A, b = random_qp(rng, nc)
        T = torque_rows(rng, Hd, gd, A, b, nc)
        D, lo, hi = T
        ok, x, _, _, w, states, tstates = solve_limited(Hd, gd, A, b, nc, T)
        assert ok
        scale = np.abs(x).max()
        np.testing.assert_allclose(x, by_quadprog(Hd, gd, A, b, nc, T), atol=1e-9 * scale)
        np.testing.assert_allclose(
            x, kkt_on_states(Hd, gd, A, b, states, nc, T, tstates), atol=1e-9 * scale
        )
        t = D @ x
        assert np.all(t <= hi + 1e-9 * scale) and np.all(t >= lo - 1e-9 * scale)
        assert np.all(w[tstates > 0] >= -1e-9) and np.all(w[tstates < 0] <= 1e-9)
        assert np.all(w[tstates == 0] == 0.0)
        n_bound += int(np.count_nonzero(tstates))
    assert n_bound > 30, "the ranges should bind on many rows"


@pytest.mark.parametrize("nc", [4, 8])
def test_torque_limited_kkt_conditions_hold(nc):
    """With binding torque rows: H x + g + A^T y + C^T z + D^T w = 0, A x = b, and
    complementarity on the torque rows (w_j (D x - bound)_j = 0), 1e-8 relative."""
    rng = np.random.default_rng(40 + nc)
    C = pyramid(nc)
    for _ in range(20):
        Hd, gd, A, b = random_qp(rng, nc)
        T = torque_rows(rng, Hd, gd, A, b, nc)
        D, lo, hi = T
        ok, x, y, z, w, _, _ = solve_limited(Hd, gd, A, b, nc, T)
        assert ok
        H, g = dense(Hd, gd, nc)
        grad = H @ x + g
        tol = 1e-8 * max(np.abs(grad).max(), np.abs(g).max())
        np.testing.assert_allclose(grad + A.T @ y + C.T @ z + D.T @ w, 0.0, atol=tol)
        np.testing.assert_allclose(A @ x, b, atol=1e-8 * np.abs(b).max())
        t = D @ x
        slack = np.where(w > 0, hi - t, np.where(w < 0, t - lo, 0.0))
        assert np.all(np.abs(w * slack) <= 1e-8 * (1.0 + np.abs(w).max()) * np.abs(t).max())


def iterate(Hd, gd, A, b, nc, states, T=None, tstates=None, max_steps=kern.MAX_STEPS):
    """solve_from_states from ``states``, ``tstates`` (default all free):
    ``(steps, x, y, z, w, states, tstates)``."""
    D, lo, hi = no_torque_rows(nc) if T is None else T
    states = states.copy()
    tstates = np.zeros(len(lo), np.int64) if tstates is None else tstates.copy()
    x, y, z, w = np.zeros(NV + 3 * nc), np.zeros(8), np.zeros(4 * nc), np.zeros(len(lo))
    steps = kern.solve_from_states(
        Hd, gd, A, b, D, lo, hi, states, tstates, MU, HF, x, y, z, w, max_steps
    )
    return steps, x, y, z, w, states, tstates


def test_stale_torque_guess_is_refused_or_iterated_to_the_optimum():
    """From the optimum's active set with one torque row's state flipped (a binding row
    freed, a free one put at its upper bound), the solve on exactly that set either
    returns the optimum or refuses it, never a wrong answer; the active-set iteration
    from it always reaches the optimum (quadprog's, 1e-8), in one step or more. (On
    these random problems, with many more active rows than a walk's, one wrong torque
    row can make many multipliers negative, and the iteration then takes tens of solves:
    the bound on them is raised here; in the WBC a tick beyond it falls back.)"""
    rng = np.random.default_rng(50)
    for _ in range(20):
        Hd, gd, A, b = random_qp(rng, 8)
        T = torque_rows(rng, Hd, gd, A, b, 8)
        D, lo, hi = T
        x_opt = by_quadprog(Hd, gd, A, b, 8, T)
        states, tstates = np.zeros(8, np.int64), np.zeros(12, np.int64)
        kern.learn_states(x_opt, NV, MU, states, D, lo, hi, tstates)
        for j in range(12):
            stale = tstates.copy()
            stale[j] = 0 if tstates[j] else 1
            ok, x, *_ = solve_limited(Hd, gd, A, b, 8, T, states=states.copy(), tstates=stale)
            if ok:
                np.testing.assert_allclose(x, x_opt, atol=1e-8 * np.abs(x_opt).max())
            steps, x, *_ = iterate(Hd, gd, A, b, 8, states, T, stale, max_steps=1000)
            assert steps >= 1
            np.testing.assert_allclose(x, x_opt, atol=1e-8 * np.abs(x_opt).max())


def apex_problem(rng):
    """A problem whose optimum is built by hand: corner 0 at the pyramid's apex with a
    multiplier strictly inside the rows' cone, corner 1 sliding on row 0 (positive
    multiplier), corners 2, 3 strictly inside their pyramids."""
    nc = 4
    Hd, _, A, _ = random_qp(rng, nc)
    H, _ = dense(Hd, np.zeros(NV), nc)
    C = pyramid(nc)
    x = np.zeros(NV + 3 * nc)
    x[:NV] = rng.normal(size=NV)
    x[NV + 3 : NV + 6] = [MU * 2.0, 0.3, 2.0]  # on row 0: f_x = mu f_z
    x[NV + 6 : NV + 9] = [0.1, -0.2, 3.0]
    x[NV + 9 : NV + 12] = [-0.3, 0.1, 1.5]
    y = rng.normal(size=8)
    y[0] = 1.0 + abs(y[0])
    z = np.zeros(4 * nc)
    z[0:4] = [0.2, 0.5, 0.1, 0.3]  # apex: l = P^T z, strictly inside the cone
    z[4] = 0.7
    # No linear force cost (as in the WBC): stationarity in the forces,
    # h_f f + A_f^T y + C_f^T z = 0, fixes row 0 of A's force columns.
    t = -(HF * x[NV:] + C[:, NV:].T @ z)
    A[0, NV:] = (t - A[1:, NV:].T @ y[1:]) / y[0]
    g = -(H @ x + A.T @ y + C.T @ z)
    np.testing.assert_allclose(g[NV:], 0.0, atol=1e-12)
    return Hd, g[:NV], A, A @ x, x


def test_degenerate_apex_found_from_a_stale_guess():
    """A corner at the apex (all four pyramid rows active, linearly dependent) and a
    sliding corner: the solve on the stale all-free set refuses it; the active-set
    iteration from it finds the optimum exactly, the apex corner unloaded, with a
    non-negative split of its multiplier; quadprog agrees; the fallback route (learn
    quadprog's states, solve on them) gives the same."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        Hd, gd, A, b, x_opt = apex_problem(rng)
        assert np.all(pyramid(4) @ x_opt <= 1e-12)
        stale = np.zeros(4, np.int64)
        ok, *_ = solve_fresh(Hd, gd, A, b, 4, states=stale)
        assert not ok
        steps, x, _, z, _, states, _ = iterate(Hd, gd, A, b, 4, stale)
        assert steps >= 1
        assert states[0] == kern.UNLOADED_STATE and states[1] == 1
        assert states[2] == 0 and states[3] == 0
        np.testing.assert_allclose(x, x_opt, atol=1e-9 * np.abs(x_opt).max())
        assert np.all(z >= -1e-9)
        x_qp = by_quadprog(Hd, gd, A, b, 4)
        np.testing.assert_allclose(x_qp, x_opt, atol=1e-7 * np.abs(x_opt).max())
        ok, x, _, z, states = solve_fresh(Hd, gd, A, b, 4)
        assert ok
        assert states[0] == kern.UNLOADED_STATE and states[1] == 1
        np.testing.assert_allclose(x, x_opt, atol=1e-9 * np.abs(x_opt).max())
        assert np.all(z >= -1e-9)


def test_wrong_guess_is_not_accepted():
    """Guessing every corner unloaded when the optimum loads three of them fails the
    optimality checks (the exact solve refuses it); the iteration leaves it for the
    optimum."""
    rng = np.random.default_rng(4)
    Hd, gd, A, b, x_opt = apex_problem(rng)
    guess = np.full(4, -1, np.int64)
    ok, *_ = solve_fresh(Hd, gd, A, b, 4, states=guess)
    assert not ok
    steps, x, *_ = iterate(Hd, gd, A, b, 4, guess)
    assert steps >= 1
    np.testing.assert_allclose(x, x_opt, atol=1e-9 * np.abs(x_opt).max())


def test_clamp_matches_support_polygon():
    """clamp_to_hull equals SupportPolygon(points).clamp(p, 1e-3).zmp to 1e-12 m for two
    random soles' corners (8 points, often overlapping hulls) and points inside, near
    and outside the hull, and for one sole's 4 corners."""
    rng = np.random.default_rng(5)
    for trial in range(300):
        soles = 1 if trial % 3 == 0 else 2
        pts = []
        for _ in range(soles):
            c = rng.uniform(-0.15, 0.15, 2)
            yaw = rng.uniform(-0.5, 0.5)
            R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
            local = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])
            pts.append(c + local @ R.T)
        pts = np.vstack(pts)
        p = rng.uniform(-0.3, 0.3, 2)
        expected = SupportPolygon(pts).clamp(p, 1e-3).zmp
        corners = np.column_stack([pts, np.zeros(len(pts))])
        ok, x, y = kern.clamp_to_hull(corners, float(p[0]), float(p[1]), 1e-3)
        assert ok
        np.testing.assert_allclose([x, y], expected, atol=1e-12)


def test_clamp_reports_a_degenerate_hull():
    """Collinear corners span no polygon: the clamp says so instead of returning a point."""
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [0.3, 0.0, 0.0]])
    ok, _, _ = kern.clamp_to_hull(pts, 0.0, 0.0, 1e-3)
    assert not ok


def test_results_do_not_depend_on_memory_layout():
    """The same problem in arrays at different 8-byte offsets gives bit-identical x, y, z
    (no alignment-dependent kernels)."""
    rng = np.random.default_rng(6)
    Hd, gd, A, b = random_qp(rng, 8)
    ok, x0, y0, z0, states = solve_fresh(Hd, gd, A, b, 8)
    assert ok

    def shifted(a, k):
        raw = np.empty(a.size + 8)
        out = raw[k : k + a.size].reshape(a.shape)
        out[...] = a
        return out

    for k in range(1, 8):
        st = states.copy()
        x, y, z = shifted(np.zeros_like(x0), k), shifted(np.zeros(8), k), np.zeros_like(z0)
        D, lo, hi = no_torque_rows(8)
        ok = kern.solve_on_states(
            shifted(Hd, k), shifted(gd, k), shifted(A, k), shifted(b, k), D, lo, hi, st,
            np.zeros(0, np.int64), MU, HF, x, y, z, np.zeros(0),
        )  # fmt: skip
        assert ok
        assert np.array_equal(x, x0) and np.array_equal(y, y0) and np.array_equal(z, z0)


# --------------------------------------------------------------------------- Pinocchio terms


def test_frame_terms_equal_pinocchios(robot):
    """frame_jacobian_lwa and frame_classical_acceleration_lwa, fed Pinocchio's joint-level
    arrays (data.J, oMf, oMi, v, a after computeAllTerms), equal getFrameJacobian and
    getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED) at random states, to rounding
    (1e-15 of the largest entry: the kernel follows Eigen's order of additions, so with
    this Pinocchio build they agree bit for bit, but the loop's reproducibility rests on
    the kernel alone, not on matching another build's summation order)."""
    model = robot.pin_model
    data = model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rng = np.random.default_rng(7)
    lower = np.concatenate([-np.ones(7), model.lowerPositionLimit[7:]])
    upper = np.concatenate([np.ones(7), model.upperPositionLimit[7:]])
    jac, acc = np.empty((6, model.nv)), np.empty(6)
    for _ in range(200):
        q = pin.randomConfiguration(model, lower, upper)
        v = rng.normal(0.0, 1.0, model.nv)
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        for fid in robot.sole_frame_ids.values():
            frame = model.frames[fid]
            joint = frame.parentJoint
            chain = np.zeros(model.nv, np.int64)
            for i in model.supports[joint][1:]:
                chain[model.joints[i].idx_v : model.joints[i].idx_v + model.joints[i].nv] = 1
            kern.frame_jacobian_lwa(data.J, data.oMf[fid].translation, chain, jac)
            expected_jac = pin.getFrameJacobian(model, data, fid, lwa)
            np.testing.assert_allclose(
                jac, expected_jac, rtol=0, atol=1e-15 * np.abs(expected_jac).max()
            )
            kern.frame_classical_acceleration_lwa(
                data.oMi[joint].rotation,
                data.v[joint].vector,
                data.a[joint].vector,
                frame.placement.translation,
                acc,
            )
            expected = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
            np.testing.assert_allclose(acc, expected, rtol=0, atol=1e-15 * np.abs(expected).max())


@pytest.mark.parametrize("n_feet", [1, 2])
def test_workspace_views_tile_the_record(n_feet):
    """Every layout's views (qp_kernels.views, as Python reads them) have the shapes the
    layout's sizes give, are C-contiguous, lie inside the one record and overlap no other
    view: what a kernel writes through one field is never read back through another."""
    work = kern.new_workspace(NV, n_feet)
    w = kern.workspace_views(work.array)
    nc = 4 * n_feet
    n = NV + 3 * nc
    shapes = {"A": (8, n), "JcT": (NV, 3 * nc), "D": (NV - 6, n), "corners": (nc, 3),
              "forces": (nc, 3), "x": (n,), "z": (4 * nc,), "states": (nc,),
              "Hd": (NV, NV), "gd": (NV,)}  # fmt: skip
    for name, shape in shapes.items():
        assert getattr(w, name).shape == shape, name
    start = work.array.__array_interface__["data"][0]
    spans = []
    for name in kern.QpWork._fields:
        view = getattr(w, name)
        assert view.flags.c_contiguous, name
        assert np.shares_memory(view, work.array), name
        lo = view.__array_interface__["data"][0] - start
        spans.append((lo, lo + view.nbytes, name))
        assert 0 <= lo and lo + view.nbytes <= work.array.nbytes, name
    spans.sort()
    for (_, end, a), (lo, _, b) in zip(spans[:-1], spans[1:], strict=True):
        assert end <= lo, f"{a} overlaps {b}"
    # Python's views and the kernel's are the same memory: written here, read there.
    w.A[...] = np.arange(w.A.size).reshape(w.A.shape)
    np.testing.assert_array_equal(kern.views(work.array).A, w.A)
    assert int(work.view.n_feet) == n_feet
