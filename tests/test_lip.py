"""Tests of biped_dcm.lip: closed forms against numerical integration of eq. (3)/(11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from biped_dcm.lip import (
    GRAVITY,
    LipState,
    com_height_from_omega,
    dcm_from_com,
    dcm_propagate,
    lip_propagate,
    omega_from_com_height,
)

OMEGA = 4.427


def _integrate_lip(x0, v0, p, omega, dt):
    """Integrate eq. (3) numerically for both axes."""

    def rhs(_t, s):
        x, v = s[:2], s[2:]
        return np.concatenate([v, omega**2 * (x - p)])

    sol = solve_ivp(rhs, (0.0, dt), np.concatenate([x0, v0]), rtol=1e-12, atol=1e-14)
    return sol.y[:2, -1], sol.y[2:, -1]


def test_omega_and_height_are_inverse():
    """omega_from_com_height and com_height_from_omega invert each other and match sqrt(g/z)."""
    assert omega_from_com_height(0.5) == pytest.approx(math.sqrt(9.81 / 0.5), rel=1e-15)
    assert GRAVITY == 9.81
    for z in (0.3, 0.5, 0.9):
        assert com_height_from_omega(omega_from_com_height(z)) == pytest.approx(z, rel=1e-14)
    assert omega_from_com_height(1.0, gravity=4.0) == pytest.approx(2.0)
    assert com_height_from_omega(2.0, gravity=4.0) == pytest.approx(1.0)


@pytest.mark.parametrize("bad", [0.0, -0.1, math.inf, math.nan])
def test_omega_from_com_height_rejects_bad_height(bad):
    """A non-positive or non-finite COM height is a ValueError."""
    with pytest.raises(ValueError, match="com_height"):
        omega_from_com_height(bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_bad_gravity_is_rejected(bad):
    """A non-positive or non-finite gravity is a ValueError in both conversions."""
    with pytest.raises(ValueError, match="gravity"):
        omega_from_com_height(0.5, gravity=bad)
    with pytest.raises(ValueError, match="gravity"):
        com_height_from_omega(4.0, gravity=bad)


@pytest.mark.parametrize("bad", [0.0, -4.0, math.inf])
def test_com_height_from_omega_rejects_bad_omega(bad):
    """A non-positive or non-finite omega is a ValueError."""
    with pytest.raises(ValueError, match="omega"):
        com_height_from_omega(bad)


def test_dcm_from_com_single_and_stacked():
    """eq. (10) holds element-wise for a (2,) state and a stack of (N, 2) states."""
    rng = np.random.default_rng(0)
    com = rng.normal(size=(5, 2))
    vel = rng.normal(size=(5, 2))
    stacked = dcm_from_com(com, vel, OMEGA)
    assert stacked.shape == (5, 2)
    for i in range(5):
        single = dcm_from_com(com[i], vel[i], OMEGA)
        assert single.shape == (2,)
        np.testing.assert_allclose(single, [com[i, j] + vel[i, j] / OMEGA for j in range(2)])
        np.testing.assert_allclose(stacked[i], single)


def test_lip_propagate_matches_numerical_integration():
    """The closed form (5) equals solve_ivp of eq. (3) for random states, ZMPs and durations."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        x0, v0, p = rng.normal(size=(3, 2)) * [[0.2], [0.5], [0.2]]
        dt = rng.uniform(0.01, 1.0)
        omega = rng.uniform(2.0, 6.0)
        state = lip_propagate(x0, v0, p, omega, dt)
        assert isinstance(state, LipState)
        x_ref, v_ref = _integrate_lip(x0, v0, p, omega, dt)
        np.testing.assert_allclose(state.com, x_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(state.com_vel, v_ref, rtol=1e-10, atol=1e-12)


def test_lip_propagate_zero_duration_and_equilibrium():
    """dt = 0 returns the initial state; a COM at rest on its ZMP stays there."""
    x0 = np.array([0.1, -0.2])
    v0 = np.array([0.3, 0.4])
    state = lip_propagate(x0, v0, np.array([0.5, 0.5]), OMEGA, 0.0)
    np.testing.assert_allclose(state.com, x0)
    np.testing.assert_allclose(state.com_vel, v0)
    rest = lip_propagate(x0, np.zeros(2), x0, OMEGA, 0.7)
    np.testing.assert_allclose(rest.com, x0, atol=1e-15)
    np.testing.assert_allclose(rest.com_vel, 0.0, atol=1e-15)


def test_lip_propagate_is_a_flow():
    """Propagating by a then b equals propagating by a + b, and -dt undoes dt."""
    x0, v0, p = np.array([0.1, 0.0]), np.array([0.2, -0.1]), np.array([0.05, 0.02])
    a = lip_propagate(x0, v0, p, OMEGA, 0.3)
    ab = lip_propagate(a.com, a.com_vel, p, OMEGA, 0.4)
    direct = lip_propagate(x0, v0, p, OMEGA, 0.7)
    np.testing.assert_allclose(ab.com, direct.com, rtol=1e-12)
    np.testing.assert_allclose(ab.com_vel, direct.com_vel, rtol=1e-12)
    back = lip_propagate(direct.com, direct.com_vel, p, OMEGA, -0.7)
    np.testing.assert_allclose(back.com, x0, atol=1e-12)
    np.testing.assert_allclose(back.com_vel, v0, atol=1e-12)


def test_dcm_propagate_matches_numerical_integration():
    """xi(dt) = p + e^(w dt)(xi - p) equals solve_ivp of xi' = w (xi - p), eq. (11)."""
    rng = np.random.default_rng(2)
    for _ in range(10):
        xi0, p = rng.normal(size=(2, 2)) * 0.2
        dt = rng.uniform(0.001, 1.0)
        sol = solve_ivp(
            lambda _t, xi, p=p: OMEGA * (xi - p), (0.0, dt), xi0, rtol=1e-12, atol=1e-14
        )
        np.testing.assert_allclose(
            dcm_propagate(xi0, p, OMEGA, dt), sol.y[:, -1], rtol=1e-10, atol=1e-12
        )


def test_dcm_propagate_agrees_with_lip_propagate():
    """The DCM of the propagated LIP state equals the propagated DCM (eq. 5 vs eq. 11)."""
    rng = np.random.default_rng(3)
    x0, v0, p = rng.normal(size=(3, 2)) * 0.1
    for dt in (0.001, 0.1, 0.9):
        state = lip_propagate(x0, v0, p, OMEGA, dt)
        np.testing.assert_allclose(
            dcm_from_com(state.com, state.com_vel, OMEGA),
            dcm_propagate(dcm_from_com(x0, v0, OMEGA), p, OMEGA, dt),
            rtol=1e-12,
            atol=1e-14,
        )


def test_dcm_propagate_stacked():
    """dcm_propagate works row-wise on an (N, 2) stack of DCMs."""
    rng = np.random.default_rng(4)
    xi = rng.normal(size=(4, 2))
    p = np.array([0.1, -0.1])
    out = dcm_propagate(xi, p, OMEGA, 0.2)
    assert out.shape == (4, 2)
    for i in range(4):
        np.testing.assert_allclose(out[i], dcm_propagate(xi[i], p, OMEGA, 0.2))


def test_math_modules_import_no_simulator_model_or_recorder():
    """lip, planner, controllers, support and swing import neither mujoco, pinocchio nor rerun."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import biped_dcm.lip, biped_dcm.planner, biped_dcm.controllers\n"
        "import biped_dcm.support, biped_dcm.swing\n"
        "bad = [m for m in ('mujoco', 'pinocchio', 'rerun') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
