"""The whole-body QP's active-set iteration (qp_active_set.solve_from_states), checked
against quadprog (Goldfarb-Idnani in Fortran, a different implementation) and against
optimality conditions:

- random strictly convex QPs of the WBC's structure with binding torque rows, from
  random guesses of the active set (any corner state, any torque state);
- optima built by hand at their most degenerate: every corner of one sole unloaded (the
  pyramid's apex, its four rows dependent), a sliding corner, torque rows at both bounds;
- the QPs of a walk on the estimated (noisy) state, tick by tick;
- termination: the number of solves is bounded, and the bound is honoured.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import quadprog
from test_qp_kernels import HF, MU, NV, by_quadprog, dense, iterate, pyramid, random_qp
from test_qp_kernels import torque_rows as random_torque_rows

from biped_dcm.robot import qp_kernels as kern

BIG = 1000  # a bound on the solves that random problems from random guesses do not reach


def random_guess(rng, nc: int, nj: int):
    """Corner states drawn from every kind (unloaded, free, any mask of rows) and torque
    states from {-1, 0, 1}."""
    states = rng.integers(-1, 16, nc).astype(np.int64)
    return states, rng.integers(-1, 2, nj).astype(np.int64)


def assert_optimal(x, y, z, w, Hd, gd, A, b, nc, T, rel=1e-8):
    """KKT of (x, y, z, w): stationarity, A x = b, C x <= 0, the torque rows in range, z
    >= 0, w of its bound's sign and zero off its bounds (complementarity)."""
    D, lo, hi = T
    H, g = dense(Hd, gd, nc)
    C = pyramid(nc)
    grad = H @ x + g
    scale = max(np.abs(grad).max(), np.abs(g).max())
    np.testing.assert_allclose(grad + A.T @ y + C.T @ z + D.T @ w, 0.0, atol=rel * scale)
    np.testing.assert_allclose(A @ x, b, atol=rel * max(np.abs(b).max(), 1.0))
    assert np.all(C @ x <= 1e-9)
    t = D @ x
    assert np.all(t <= hi + 1e-7) and np.all(t >= lo - 1e-7)
    assert np.all(z >= -1e-9)
    assert np.all(np.abs(z * (C @ x)) <= rel * (1.0 + np.abs(z).max()))
    assert np.all(w[t < hi - 1e-6] <= 1e-9) and np.all(w[t > lo + 1e-6] >= -1e-9)


@pytest.mark.parametrize("nc", [4, 8])
def test_iteration_from_random_guesses_reaches_quadprogs_optimum(nc):
    """From random guesses, with torque rows that bind, the iteration returns the
    optimum: quadprog's to 1e-8 of its size, with multipliers meeting the KKT conditions,
    mostly after more than one solve. (These problems have many more active rows than a
    walk's and random guesses are far from them: the bound on the solves is raised.)"""
    rng = np.random.default_rng(60 + nc)
    steps_taken = []
    for _ in range(25):
        Hd, gd, A, b = random_qp(rng, nc)
        T = random_torque_rows(rng, Hd, gd, A, b, nc)
        x_qp = by_quadprog(Hd, gd, A, b, nc, T)
        for _ in range(4):
            states, tstates = random_guess(rng, nc, 12)
            steps, x, y, z, w, _, _ = iterate(Hd, gd, A, b, nc, states, T, tstates, BIG)
            assert steps >= 0
            np.testing.assert_allclose(x, x_qp, atol=1e-8 * np.abs(x_qp).max())
            assert_optimal(x, y, z, w, Hd, gd, A, b, nc, T)
            steps_taken.append(steps)
    assert np.mean(np.array(steps_taken) > 1) > 0.5, "the guesses should need iterating"


def test_iteration_terminates_and_honours_its_bound():
    """Unbounded, the iteration ends (a count, at most four solves per row it may
    change); bounded below what a guess needs, it reports failure (-1) instead of an
    answer."""
    rng = np.random.default_rng(70)
    for _ in range(20):
        Hd, gd, A, b = random_qp(rng, 8)
        T = random_torque_rows(rng, Hd, gd, A, b, 8)
        states, tstates = random_guess(rng, 8, 12)
        steps, *_ = iterate(Hd, gd, A, b, 8, states, T, tstates, max_steps=10**9)
        assert 0 <= steps <= 4 * (4 * 8 + 12)
        if steps > 0:
            short, *_ = iterate(Hd, gd, A, b, 8, states, T, tstates, max_steps=steps - 1)
            assert short == -1


def built_optimum(rng):
    """A double-support problem (8 corners) whose optimum is built by hand: the second
    sole's four corners unloaded with multipliers strictly inside the pyramid rows' cone
    (all four rows active and dependent), corner 1 sliding on row 0, corners 0, 2, 3
    inside their pyramids; torque rows 0, 1 at their upper bound, 2 at its lower (strict
    multipliers), the others inside their range. Returns (Hd, gd, A, b, T, x, tstates)."""
    nc = 8
    Hd, _, A, _ = random_qp(rng, nc)
    n = NV + 3 * nc
    D = rng.normal(0.0, 0.3, (12, n))
    C = pyramid(nc)
    x = np.zeros(n)
    x[:NV] = rng.normal(size=NV)
    x[NV : NV + 3] = [0.2, -0.1, 2.5]
    x[NV + 3 : NV + 6] = [MU * 2.0, 0.3, 2.0]  # on row 0: f_x = mu f_z
    x[NV + 6 : NV + 9] = [0.1, -0.2, 3.0]
    x[NV + 9 : NV + 12] = [-0.3, 0.1, 1.5]
    y = rng.normal(size=8)
    y[0] = 1.0 + abs(y[0])
    z = np.zeros(4 * nc)
    z[4] = 0.7
    z[16:32] = rng.uniform(0.1, 1.0, 16)  # the unloaded sole: l = P^T z, inside the cone
    w = np.zeros(12)
    w[:2] = rng.uniform(0.5, 2.0, 2)
    w[2] = -rng.uniform(0.5, 2.0)
    # Stationarity in the forces (no linear force cost, as in the WBC) fixes row 0 of A's
    # force columns; in the accelerations it fixes g_dv.
    t = -(HF * x[NV:] + C[:, NV:].T @ z + D[:, NV:].T @ w)
    A[0, NV:] = (t - A[1:, NV:].T @ y[1:]) / y[0]
    H, _ = dense(Hd, np.zeros(NV), nc)
    g = -(H @ x + A.T @ y + C.T @ z + D.T @ w)
    np.testing.assert_allclose(g[NV:], 0.0, atol=1e-12)
    tau = D @ x
    lo = tau - rng.uniform(0.5, 2.0, 12)
    hi = tau + rng.uniform(0.5, 2.0, 12)
    hi[:2] = tau[:2]
    lo[2] = tau[2]
    tstates = np.array([1, 1, -1] + [0] * 9, np.int64)
    return Hd, g[:NV], A, A @ x, (D, lo, hi), x, tstates


def test_built_degenerate_optimum_found_from_any_guess():
    """The hand-built optimum (a whole sole unloaded, a sliding corner, torque rows at
    both bounds) is found exactly (1e-9) from the all-free guess and from random ones,
    with the unloaded sole's corners reported unloaded, the sliding corner on row 0 and
    the torque rows' states those built in; quadprog agrees to 1e-7."""
    rng = np.random.default_rng(80)
    for _ in range(10):
        Hd, gd, A, b, T, x_opt, t_opt = built_optimum(rng)
        np.testing.assert_allclose(by_quadprog(Hd, gd, A, b, 8, T), x_opt, atol=1e-7 * 3.0)
        guesses = [(np.zeros(8, np.int64), np.zeros(12, np.int64))]
        guesses += [random_guess(rng, 8, 12) for _ in range(5)]
        for states, tstates in guesses:
            steps, x, y, z, w, st, ts = iterate(Hd, gd, A, b, 8, states, T, tstates, BIG)
            assert steps >= 0
            np.testing.assert_allclose(x, x_opt, atol=1e-9 * np.abs(x_opt).max())
            assert_optimal(x, y, z, w, Hd, gd, A, b, 8, T)
            assert np.all(st[4:] == kern.UNLOADED_STATE)
            assert st[1] == 1 and st[0] == st[2] == st[3] == 0
            assert np.array_equal(ts, t_opt)


def test_walk_qps_on_the_estimate_solved_without_fallback():
    """The QPs of the first 1.2 s of the tracking walk's loop (the estimated, noisy
    state): each tick's solution equals quadprog's optimum of that QP to
    1e-8 of its size; the iteration solves every tick (the fallback solver is never
    used) and steps on a good share of them (the contact's active set changes)."""
    from biped_dcm.loop import build_plan, make_backend, n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    scenario = load_scenario(root / "scenarios" / "walk_section4_tracking.toml")
    backend = make_backend(scenario, build_plan(scenario))
    wbc = backend.wbc
    solve = wbc.solve
    errors = []

    def checked(*args, **kwargs):
        sol = solve(*args, **kwargs)
        qp = wbc.last_qp()
        hi, lo = np.isfinite(qp.d_hi), np.isfinite(qp.d_lo)
        C = np.hstack([qp.A.T, -qp.C.T, -qp.D[hi].T, qp.D[lo].T])
        bq = np.concatenate([qp.b, np.zeros(qp.C.shape[0]), -qp.d_hi[hi], qp.d_lo[lo]])
        x = quadprog.solve_qp(qp.H, -qp.g, C, bq, len(qp.b))[0]
        errors.append(np.abs(qp.x - x).max() / np.abs(x).max())
        return sol

    wbc.solve = checked
    log = run_scenario(
        scenario, NullRecorder(n_ticks_for(scenario), scenario.sim.dt), backend=backend,
        stop_when=lambda log, _: "enough" if log.ticks >= 1200 else None,
    )  # fmt: skip
    assert not log.fell
    assert len(errors) == 1200
    assert max(errors) < 1e-8
    assert wbc.misses == 0
    assert wbc.hits == wbc.guessed + wbc.iterated  # the weight shift's solves included
    assert wbc.iterated > 0.2 * len(errors)
