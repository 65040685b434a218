"""Tests of biped_dcm.planner: recursion (12), in-step DCM (14), exact COM, double support."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from biped_dcm.errors import BipedDCMError, PlanError
from biped_dcm.lip import dcm_propagate
from biped_dcm.planner import DcmPlan, PlanSample

OMEGA = 4.427
T = 1.0
PAPER_STEPS = np.array([(0, 0), (0.25, 0.3), (0.5, 0), (0.75, 0.3), (1.0, 0), (1.25, 0.3)])
SECTION4_STEPS = np.array([(0, 0), (0.3, 0.3), (0.6, 0), (0.9, 0.3), (1.2, 0)])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _plans() -> list[DcmPlan]:
    """The paper plan with and without double support, and an irregular one."""
    rng = np.random.default_rng(7)
    irregular = np.cumsum(rng.uniform(-0.2, 0.3, size=(5, 2)), axis=0)
    return [
        DcmPlan(PAPER_STEPS, T, OMEGA),
        DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2),
        DcmPlan(SECTION4_STEPS, 0.8, OMEGA, double_support=0.1),
        DcmPlan(irregular, 0.6, 3.5, dcm_end=[0.1, 0.2], initial_com=[-0.05, 0.02],
                double_support=0.15),
        # Re-timed, each step with a double support of its own (step adjustment's plans).
        DcmPlan(SECTION4_STEPS, 1.0, OMEGA, double_support=0.2,
                step_times=[1.0, 0.83, 1.0, 0.9, 1.0], double_supports=[0.0, 0.2, 0.05, 0.12, 0.1]),
    ]  # fmt: skip


def _boundaries(plan: DcmPlan) -> list[float]:
    return [seg.t_start for seg in plan.segments[1:]]


# --------------------------------------------------------------- paper example


def test_paper_example_dcm_at_step_start():
    """Section 2.1: xi_6 = p_6 = xi_end, xi_5 by hand from (12), early offsets at steady state."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    e = math.exp(-OMEGA * T)
    xi = plan.dcm_at_step_start
    assert xi.shape == (7, 2)
    np.testing.assert_allclose(xi[6], (1.25, 0.3))
    np.testing.assert_allclose(xi[5], (1.25, 0.3), atol=1e-15)
    np.testing.assert_allclose(xi[4], (1.0 + 0.25 * e, 0.3 * e), rtol=1e-14)
    # Far from the end the offset xi_k - p_k reaches the periodic-gait value:
    # x: d = e (0.25 + d); y alternates sign: d = e (0.3 - d).
    dx = 0.25 * e / (1 - e)
    dy = 0.3 * e / (1 + e)
    np.testing.assert_allclose(xi[0] - PAPER_STEPS[0], (dx, dy), rtol=1e-6)
    np.testing.assert_allclose(xi[1] - PAPER_STEPS[1], (dx, -dy), rtol=1e-5)
    np.testing.assert_allclose(xi[0], (0.0030237059, 0.0035427492), atol=1e-10)


def test_paper_example_initial_com_velocity_is_small():
    """The COM starts on the first footprint with the small velocity w (xi_1 - x_1)."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    s = plan.sample(0.0)
    np.testing.assert_allclose(s.com, (0.0, 0.0))
    np.testing.assert_allclose(s.com_vel, OMEGA * plan.dcm_at_step_start[0], rtol=1e-14)
    assert np.linalg.norm(s.com_vel) < 0.03


def test_paper_example_com_midway_between_feet():
    """The exact COM of the periodic part of the paper gait swings about y = 0.15 m."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    # At the step boundaries in the middle of the walk the COM sits between the feet.
    np.testing.assert_allclose(plan.com_at_step_start[3], (0.625, 0.15), atol=1e-7)


# ------------------------------------------------------------- the recursion


@pytest.mark.parametrize("plan", _plans())
def test_dcm_at_t_end_is_dcm_end(plan: DcmPlan):
    """The recursion's end condition: the DCM at t_end equals dcm_end (also just before it)."""
    np.testing.assert_allclose(plan.dcm(plan.t_end), plan.dcm_end, atol=1e-14)
    np.testing.assert_allclose(plan.dcm(np.nextafter(plan.t_end, 0.0)), plan.dcm_end, atol=1e-12)
    np.testing.assert_allclose(plan.dcm_at_step_start[-1], plan.dcm_end)


@pytest.mark.parametrize("plan", _plans())
def test_dcm_at_step_start_matches_dcm(plan: DcmPlan):
    """dcm_at_step_start[k] and com_at_step_start[k] are the references at step k's start
    (k T unless re-timed; t_end for k = n)."""
    for k in range(plan.n_steps + 1):
        t = plan.step_start(k)
        np.testing.assert_allclose(plan.dcm(t), plan.dcm_at_step_start[k], atol=1e-13)
        np.testing.assert_allclose(plan.com(t), plan.com_at_step_start[k], atol=1e-13)


def test_forward_eq14_reaches_next_step_dcm():
    """Without double support, eq. (14) run forward over T from xi_k gives xi_{k+1}."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    for k in range(plan.n_steps):
        np.testing.assert_allclose(
            dcm_propagate(plan.dcm_at_step_start[k], PAPER_STEPS[k], OMEGA, T),
            plan.dcm_at_step_start[k + 1],
            atol=1e-13,
        )


def test_dcm_within_step_is_eq14():
    """Without double support, the DCM inside step k is p_k + e^(wt)(xi_k - p_k)."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    for k in range(plan.n_steps):
        for tau in (0.0, 0.13, 0.5, 0.87):
            expected = PAPER_STEPS[k] + math.exp(OMEGA * tau) * (
                plan.dcm_at_step_start[k] - PAPER_STEPS[k]
            )
            np.testing.assert_allclose(plan.dcm(k * T + tau), expected, atol=1e-13)


def test_dcm_and_zmp_collinear_without_double_support():
    """xi_k, xi_{k+1}, xi(t) and p_k lie on one line (section 3)."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    for k in range(plan.n_steps):
        p = PAPER_STEPS[k]
        a = plan.dcm_at_step_start[k] - p
        assert abs(_cross(a, plan.dcm_at_step_start[k + 1] - p)) < 1e-14
        assert abs(_cross(a, plan.dcm(k * T + 0.4) - p)) < 1e-14


def test_dcm_and_zmp_collinear_in_single_support_with_ramp():
    """With double support, the single-support part keeps DCM start, xi_{k+1}, p_k collinear."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.25)
    for seg in plan.segments:
        if seg.phase != "single":
            continue
        p = seg.zmp_start
        xi_next = plan.dcm_at_step_start[seg.step_index + 1]
        assert abs(_cross(seg.dcm_start - p, xi_next - p)) < 1e-14
        assert abs(_cross(seg.dcm_start - p, plan.dcm(seg.t_start + 0.3) - p)) < 1e-14


# ---------------------------------------------------- independent integration


@pytest.mark.parametrize("plan", _plans())
def test_dcm_obeys_eq11_by_numerical_integration(plan: DcmPlan):
    """Integrating xi' = w (xi - p(t)) over each segment from the plan's DCM lands on the plan."""
    w = plan.omega
    for seg in plan.segments[:-1]:
        t0, t1 = seg.t_start, seg.t_start + seg.duration
        mid = 0.5 * (t0 + t1)
        lo, hi = np.nextafter(t0, t1), np.nextafter(t1, t0)
        sol = solve_ivp(
            lambda t, xi, lo=lo, hi=hi: w * (xi - plan.zmp(min(max(t, lo), hi))),
            (t0, t1), plan.dcm(t0), t_eval=[mid, t1], rtol=1e-12, atol=1e-14,
        )  # fmt: skip
        np.testing.assert_allclose(sol.y[:, 0], plan.dcm(mid), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(sol.y[:, 1], plan.dcm(hi), rtol=1e-10, atol=1e-11)


@pytest.mark.parametrize("plan", _plans())
def test_exact_com_matches_numerical_integration(plan: DcmPlan):
    """The COM equals solve_ivp of x' = w (xi_ref(t) - x) from initial_com over the whole plan."""
    w = plan.omega
    x = plan.com(0.0)
    edges = [0.0, *_boundaries(plan), plan.t_end + 1.0]
    for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
        # Query the reference strictly inside the segment: it is smooth there.
        lo, hi = np.nextafter(t0, t1), np.nextafter(t1, t0)
        sol = solve_ivp(
            lambda t, x, lo=lo, hi=hi: w * (plan.dcm(min(max(t, lo), hi)) - x),
            (t0, t1), x, t_eval=[0.5 * (t0 + t1), t1], rtol=1e-12, atol=1e-14,
        )  # fmt: skip
        np.testing.assert_allclose(sol.y[:, 0], plan.com(0.5 * (t0 + t1)), rtol=1e-10,
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(sol.y[:, 1], plan.com(t1), rtol=1e-10, atol=1e-12)
        x = sol.y[:, 1]


@pytest.mark.parametrize("plan", _plans())
def test_com_and_zmp_obey_lip_eq3_per_step(plan: DcmPlan):
    """The plan's COM state, integrated through eq. (3) with the plan's ZMP, stays on the plan."""
    w = plan.omega
    for seg in plan.segments[:-1]:
        t0, t1 = seg.t_start, seg.t_start + seg.duration
        lo, hi = np.nextafter(t0, t1), np.nextafter(t1, t0)

        def rhs(t, s, lo=lo, hi=hi):
            return np.concatenate([s[2:], w**2 * (s[:2] - plan.zmp(min(max(t, lo), hi)))])

        s0 = plan.sample(t0)
        sol = solve_ivp(rhs, (t0, t1), np.concatenate([s0.com, s0.com_vel]), rtol=1e-12,
                        atol=1e-14)  # fmt: skip
        end = plan.sample(hi)
        np.testing.assert_allclose(sol.y[:2, -1], end.com, rtol=1e-10, atol=1e-11)
        np.testing.assert_allclose(sol.y[2:, -1], end.com_vel, rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------ continuity


@pytest.mark.parametrize("plan", _plans())
def test_dcm_and_com_continuous_at_every_boundary(plan: DcmPlan):
    """DCM and COM have no jump at step boundaries and at both ends of every ZMP ramp."""
    for tb in [*_boundaries(plan), *(k * plan.step_time for k in range(1, plan.n_steps))]:
        before, after = plan.sample(np.nextafter(tb, -1.0)), plan.sample(tb)
        np.testing.assert_allclose(before.dcm, after.dcm, atol=1e-12)
        np.testing.assert_allclose(before.com, after.com, atol=1e-12)
        # COM velocity w (xi - x) is continuous too.
        np.testing.assert_allclose(before.com_vel, after.com_vel, atol=1e-11)


@pytest.mark.parametrize("plan", _plans()[1:])
def test_dcm_is_c1_and_zmp_continuous_with_double_support(plan: DcmPlan):
    """With D > 0 the ZMP is continuous, so the DCM velocity w (xi - p) is continuous as well."""
    assert plan.double_support > 0
    # At t_end the ZMP moves to dcm_end, which need not be the last footprint.
    for tb in _boundaries(plan)[:-1]:
        before, after = plan.sample(np.nextafter(tb, -1.0)), plan.sample(tb)
        np.testing.assert_allclose(before.zmp, after.zmp, atol=1e-12)
        np.testing.assert_allclose(before.dcm_vel, after.dcm_vel, atol=1e-10)


def test_zmp_jumps_without_double_support():
    """With D = 0 the ZMP switches footprints instantly at each step boundary (the paper)."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    for k in range(1, plan.n_steps):
        np.testing.assert_array_equal(plan.zmp(np.nextafter(k * T, 0.0)), PAPER_STEPS[k - 1])
        np.testing.assert_array_equal(plan.zmp(k * T), PAPER_STEPS[k])
        assert plan.phase(k * T) == "single"


def test_double_support_ramp_is_linear():
    """During the double-support phase the ZMP moves linearly from footsteps[k-1] to [k]."""
    D = 0.2
    plan = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=D)
    for k in range(1, plan.n_steps):
        a, b = PAPER_STEPS[k - 1], PAPER_STEPS[k]
        for frac in (0.0, 0.25, 0.5, 1.0):
            np.testing.assert_allclose(plan.zmp(k * T + frac * D), a + frac * (b - a), atol=1e-14)
        s = plan.sample(k * T + 0.5 * D)
        assert s.phase == "double" and s.step_index == k
        np.testing.assert_allclose(s.zmp_vel, (b - a) / D)
        assert plan.phase(k * T + D) == "single"
        np.testing.assert_array_equal(plan.zmp(k * T + D + 0.3), b)
    assert plan.phase(0.0) == "single"  # step 0 has no double support
    np.testing.assert_array_equal(plan.zmp(0.1), PAPER_STEPS[0])


def test_per_step_double_supports_place_each_ramp():
    """With ``double_supports`` step k's ZMP ramps from footsteps[k-1] to [k] over its own
    D_k (none where D_k = 0, none for step 0), then rests on footsteps[k]; the lift-off of
    the gait built on it comes D_k after the step's start."""
    from biped_dcm.gait import gait_schedule

    ds = [0.3, 0.2, 0.05, 0.0, 0.1, 0.15]  # entry 0 ignored
    plan = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2, double_supports=ds)
    np.testing.assert_array_equal(plan.double_supports, [0.0, *ds[1:]])
    assert plan.phase(0.1) == "single"
    for k in range(1, plan.n_steps):
        a, b, d = PAPER_STEPS[k - 1], PAPER_STEPS[k], ds[k]
        if d == 0.0:
            assert plan.phase(k * T + 1e-9) == "single"
            np.testing.assert_array_equal(plan.zmp(k * T + 1e-9), b)
            continue
        for frac in (0.0, 0.5, 1.0):
            np.testing.assert_allclose(plan.zmp(k * T + frac * d), a + frac * (b - a), atol=1e-14)
        assert plan.phase(k * T + 0.5 * d) == "double"
        assert plan.phase(k * T + d + 1e-9) == "single"
    steps = gait_schedule(plan, 0.3).steps
    for s in steps[1:]:
        assert s.t_liftoff == pytest.approx(s.t_start + ds[s.index], abs=1e-12)
    # Every step at the nominal D is the scalar plan, to the last bit.
    same = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2, double_supports=[0.2] * 6)
    ref = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2)
    np.testing.assert_array_equal(same.dcm_at_step_start, ref.dcm_at_step_start)
    np.testing.assert_array_equal(same.com_at_step_start, ref.com_at_step_start)


def test_tiny_double_support_tends_to_the_paper_plan():
    """As D -> 0 the double-support plan converges to the instantaneous-exchange plan."""
    ref = DcmPlan(PAPER_STEPS, T, OMEGA)
    near = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=1e-7)
    np.testing.assert_allclose(near.dcm_at_step_start, ref.dcm_at_step_start, atol=1e-7)
    np.testing.assert_allclose(near.com_at_step_start, ref.com_at_step_start, atol=1e-7)
    for t in (0.3, 1.5, 2.7, 5.9):
        np.testing.assert_allclose(near.dcm(t), ref.dcm(t), atol=1e-7)


# ----------------------------------------------------------- sample consistency


@pytest.mark.parametrize("plan", _plans())
def test_com_velocity_points_at_dcm_everywhere(plan: DcmPlan):
    """com_vel == w (dcm - com) and com_acc == w^2 (com - zmp) at every sampled instant."""
    w = plan.omega
    for t in np.linspace(-0.5, plan.t_end + 2.0, 777):
        s = plan.sample(t)
        np.testing.assert_allclose(s.com_vel, w * (s.dcm - s.com), atol=1e-12)
        np.testing.assert_allclose(s.com_acc, w**2 * (s.com - s.zmp), atol=1e-11)
        np.testing.assert_allclose(s.dcm_vel, w * (s.dcm - s.zmp), atol=1e-11)


@pytest.mark.parametrize("plan", _plans())
def test_sample_agrees_with_fast_paths(plan: DcmPlan):
    """sample(t) holds the same ZMP, DCM and COM as zmp(t), dcm(t), com(t)."""
    for t in np.linspace(-0.2, plan.t_end + 0.5, 301):
        s = plan.sample(t)
        assert isinstance(s, PlanSample)
        assert s.t == t
        np.testing.assert_allclose(s.zmp, plan.zmp(t), atol=1e-15)
        np.testing.assert_allclose(s.dcm, plan.dcm(t), atol=1e-15)
        np.testing.assert_allclose(s.com, plan.com(t), atol=1e-15)
        assert s.step_index == plan.step_index(max(t, 0.0))
        assert s.phase == plan.phase(t)


@pytest.mark.parametrize("plan", _plans())
def test_derivatives_match_finite_differences(plan: DcmPlan):
    """zmp_vel, dcm_vel, com_vel, com_acc equal central differences inside each segment."""
    h = 1e-6
    for seg in plan.segments[:-1]:
        t = seg.t_start + 0.37 * seg.duration
        s, sp, sm = plan.sample(t), plan.sample(t + h), plan.sample(t - h)
        np.testing.assert_allclose(s.zmp_vel, (sp.zmp - sm.zmp) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(s.dcm_vel, (sp.dcm - sm.dcm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(s.com_vel, (sp.com - sm.com) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(s.com_acc, (sp.com_vel - sm.com_vel) / (2 * h), atol=1e-5)


def test_fast_paths_return_fresh_arrays():
    """Mutating a returned array does not change the plan."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    for f in (plan.zmp, plan.dcm, plan.com):
        a = f(0.5)
        a += 1.0
        np.testing.assert_allclose(f(0.5), a - 1.0)


def test_plan_does_not_alias_inputs():
    """Changing the caller's arrays after construction leaves the plan unchanged."""
    steps = PAPER_STEPS.copy()
    end = np.array([1.25, 0.3])
    plan = DcmPlan(steps, T, OMEGA, dcm_end=end)
    before = plan.dcm(0.5)
    steps[:] = 9.0
    end[:] = 9.0
    np.testing.assert_array_equal(plan.dcm(0.5), before)
    np.testing.assert_array_equal(plan.footsteps, PAPER_STEPS)
    with pytest.raises(ValueError):
        plan.footsteps[0, 0] = 1.0


# ---------------------------------------------------------- outside the plan


@pytest.mark.parametrize("plan", _plans())
def test_after_t_end_dcm_held_and_com_converges_exponentially(plan: DcmPlan):
    """After t_end: ZMP = DCM = dcm_end, COM - dcm_end decays as e^(-w (t - t_end))."""
    x_end = plan.com_at_step_start[-1]
    for dt in (0.0, 0.1, 1.0, 5.0, 1e4):
        t = plan.t_end + dt
        s = plan.sample(t)
        assert s.phase == "final" and s.step_index == plan.n_steps - 1
        np.testing.assert_array_equal(s.zmp, plan.dcm_end)
        np.testing.assert_array_equal(s.dcm, plan.dcm_end)
        np.testing.assert_array_equal(s.dcm_vel, 0.0)
        expected = plan.dcm_end + (x_end - plan.dcm_end) * math.exp(-plan.omega * dt)
        np.testing.assert_allclose(s.com, expected, atol=1e-14)
        np.testing.assert_allclose(plan.com(t), expected, atol=1e-14)
        assert np.all(np.isfinite(s.com_acc))
    assert plan.time_to_step_end(plan.t_end + 1.0) == 0.0


def test_before_start_holds_t0_values():
    """For t < 0 every reference equals its t = 0 value."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2)
    s0 = plan.sample(0.0)
    for t in (-1e-9, -0.5, -100.0):
        s = plan.sample(t)
        for name in ("zmp", "zmp_vel", "dcm", "dcm_vel", "com", "com_vel", "com_acc"):
            np.testing.assert_array_equal(getattr(s, name), getattr(s0, name))
        assert s.step_index == 0 and s.phase == s0.phase
        np.testing.assert_array_equal(plan.dcm(t), plan.dcm(0.0))
        assert plan.time_to_step_end(t) == plan.step_time


# ---------------------------------------------------------------------- timing


def test_timing_queries():
    """step_start/step_end/step_index/time_to_step_end follow step k = [k T, (k+1) T]."""
    plan = DcmPlan(PAPER_STEPS, 0.8, OMEGA, double_support=0.1)
    assert plan.n_steps == 6
    assert plan.t_end == pytest.approx(4.8)
    assert plan.step_start(2) == pytest.approx(1.6)
    assert plan.step_end(2) == pytest.approx(2.4)
    assert plan.step_index(0.0) == 0
    assert plan.step_index(0.79) == 0
    assert plan.step_index(plan.step_start(1)) == 1  # a boundary belongs to the new step
    assert plan.step_index(-3.0) == 0
    assert plan.step_index(4.7) == 5
    assert plan.step_index(100.0) == 5
    assert plan.time_to_step_end(1.7) == pytest.approx(0.7)
    assert plan.time_to_step_end(plan.step_start(3)) == pytest.approx(0.8)
    assert plan.time_to_step_end(np.nextafter(plan.step_end(3), 0.0)) >= 0.0
    assert plan.time_to_step_end(plan.t_end) == 0.0


def test_defaults_and_custom_end_points():
    """dcm_end defaults to the last footprint, initial_com to the first; both can be set."""
    plan = DcmPlan(PAPER_STEPS, T, OMEGA)
    np.testing.assert_array_equal(plan.dcm_end, PAPER_STEPS[-1])
    np.testing.assert_array_equal(plan.com(0.0), PAPER_STEPS[0])
    custom = DcmPlan(PAPER_STEPS, T, OMEGA, dcm_end=(1.25, 0.15), initial_com=(0.01, 0.1))
    np.testing.assert_allclose(custom.dcm(custom.t_end), (1.25, 0.15), atol=1e-14)
    np.testing.assert_array_equal(custom.com(0.0), (0.01, 0.1))
    assert custom.com_at_step_start.shape == (7, 2)
    assert custom.double_support == 0.0 and custom.omega == OMEGA and custom.step_time == T


# ---------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"footsteps": [(0.0, 0.0)]}, "at least two"),
        ({"footsteps": np.zeros((0, 2))}, "at least two"),
        ({"footsteps": np.zeros((3, 3))}, r"shape \(n, 2\)"),
        ({"footsteps": np.zeros(4)}, r"shape \(n, 2\)"),
        ({"footsteps": [[0.0, 0.0], [1.0]]}, "footsteps"),
        ({"footsteps": [[0.0, 0.0], ["a", 1.0]]}, "footsteps"),
        ({"footsteps": [(0.0, 0.0), (np.nan, 0.0)]}, "finite"),
        ({"footsteps": [(0.0, 0.0), (np.inf, 0.0)]}, "finite"),
        ({"step_time": 0.0}, "step_time"),
        ({"step_time": -1.0}, "step_time"),
        ({"step_time": math.nan}, "step_time"),
        ({"step_time": "fast"}, "step_time"),
        ({"omega": 0.0}, "omega"),
        ({"omega": -4.0}, "omega"),
        ({"omega": math.inf}, "omega"),
        ({"omega": 10.0, "step_time": 80.0}, "too large"),
        ({"double_support": -0.1}, "double_support"),
        ({"double_support": 1.0}, "double_support"),
        ({"double_support": 1.5}, "double_support"),
        ({"double_support": math.nan}, "double_support"),
        ({"double_supports": [0.0, 0.2]}, "double_supports must be 6"),
        ({"double_supports": [0.0, 0.2, -0.1, 0.2, 0.2, 0.2]}, "double_supports"),
        ({"double_supports": [0.0, 0.2, math.nan, 0.2, 0.2, 0.2]}, "double_supports"),
        ({"double_supports": [0.0, 0.2, 1.0, 0.2, 0.2, 0.2]}, "double_supports"),
        (
            {"double_supports": [0.0, 0.2, 0.6, 0.2, 0.2, 0.2], "step_times": [1, 1, 0.5, 1, 1, 1]},
            "step_times",
        ),
        ({"dcm_end": (1.0, 0.0, 0.0)}, "dcm_end"),
        ({"dcm_end": (np.nan, 0.0)}, "dcm_end"),
        ({"dcm_end": "here"}, "dcm_end"),
        ({"initial_com": (0.0,)}, "initial_com"),
        ({"initial_com": (0.0, math.inf)}, "initial_com"),
    ],
)
def test_invalid_inputs_raise_plan_error(kwargs, match):
    """Every invalid input raises PlanError (a BipedDCMError) with a message naming it."""
    args = {"footsteps": PAPER_STEPS, "step_time": T, "omega": OMEGA} | kwargs
    with pytest.raises(PlanError, match=match) as info:
        DcmPlan(**args)
    assert isinstance(info.value, BipedDCMError)


def test_zmp_at_t_end_continuous_only_for_default_dcm_end():
    """At t_end the ZMP moves to dcm_end: no jump for the default (last footprint) only."""
    default = DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2)
    before = np.nextafter(default.t_end, 0.0)
    np.testing.assert_array_equal(default.zmp(before), default.zmp(default.t_end))
    custom = DcmPlan(PAPER_STEPS, T, OMEGA, dcm_end=(1.25, 0.15))
    np.testing.assert_array_equal(custom.zmp(before), PAPER_STEPS[-1])
    np.testing.assert_array_equal(custom.zmp(custom.t_end), (1.25, 0.15))
