"""Tests of biped_dcm.controllers: eq. (15), eq. (17), open loop, the factory."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from biped_dcm.controllers import (
    CONTROLLER_KINDS,
    EndOfStep,
    OpenLoop,
    Tracking,
    ZmpController,
    make_controller,
)
from biped_dcm.lip import dcm_propagate
from biped_dcm.planner import DcmPlan

OMEGA = 4.427
T = 1.0
DT = 1e-3
PAPER_STEPS = np.array([(0, 0), (0.25, 0.3), (0.5, 0), (0.75, 0.3), (1.0, 0), (1.25, 0.3)])


@pytest.fixture(scope="module")
def plan() -> DcmPlan:
    return DcmPlan(PAPER_STEPS, T, OMEGA)


@pytest.fixture(scope="module")
def plan_ds() -> DcmPlan:
    return DcmPlan(PAPER_STEPS, T, OMEGA, double_support=0.2)


def _simulate_step(ctrl, plan: DcmPlan, k: int, xi0: np.ndarray, dt: float = DT) -> np.ndarray:
    """Run step k sampled at 1/dt with a zero-order-hold ZMP; return the final DCM."""
    xi = np.array(xi0, dtype=float)
    n = round(plan.step_time / dt)
    for i in range(n):
        t = plan.step_start(k) + i * dt
        xi = dcm_propagate(xi, ctrl.zmp(t, xi, plan), plan.omega, dt)
    return xi


# ------------------------------------------------------------------ open loop


def test_open_loop_is_the_planned_zmp(plan_ds):
    """OpenLoop returns plan.zmp(t) whatever the measured DCM."""
    ctrl = OpenLoop()
    rng = np.random.default_rng(0)
    for t in (0.0, 0.5, 1.1, 3.9, 7.0):
        np.testing.assert_array_equal(ctrl.zmp(t, rng.normal(size=2), plan_ds), plan_ds.zmp(t))


# ---------------------------------------------------------------- end of step


@pytest.mark.parametrize("fixture", ["plan", "plan_ds"])
def test_zero_error_gives_planned_zmp(fixture, request):
    """With the measured DCM on the plan, both feedback controllers command the planned ZMP."""
    plan = request.getfixturevalue(fixture)
    eos, trk = EndOfStep(), Tracking()
    dT = trk.lookahead(plan.omega)
    for t in np.linspace(0.0, plan.t_end + 1.0, 401):
        np.testing.assert_allclose(eos.zmp(t, plan.dcm(t), plan), plan.zmp(t), atol=1e-12)
        # Tracking: only where t and t + dT share one constant-ZMP segment.
        if (
            plan.phase(t) != "double"
            and plan.phase(t + dT) == plan.phase(t)
            and (plan.step_index(t + dT) == plan.step_index(t) or t >= plan.t_end)
        ):
            np.testing.assert_allclose(trk.zmp(t, plan.dcm(t), plan), plan.zmp(t), atol=1e-11)


def test_end_of_step_equals_eq15_with_constant_zmp(plan_ds):
    """In single support EndOfStep is eq. (15): (xi_{k+1} - b xi_m)/(1 - b), b = e^(w(T-t))."""
    ctrl = EndOfStep()
    rng = np.random.default_rng(1)
    for _ in range(50):
        k = int(rng.integers(0, plan_ds.n_steps))
        t = k * T + rng.uniform(0.2, T - 0.03)  # single support, above the horizon floor
        assert plan_ds.phase(t) == "single"
        xi_m = plan_ds.dcm(t) + rng.normal(size=2) * 0.05
        b = math.exp(OMEGA * ((k + 1) * T - t))
        eq15 = (plan_ds.dcm_at_step_start[k + 1] - b * xi_m) / (1.0 - b)
        np.testing.assert_allclose(ctrl.zmp(t, xi_m, plan_ds), eq15, atol=1e-11)


@pytest.mark.parametrize("fixture", ["plan", "plan_ds"])
@pytest.mark.parametrize("k", [0, 2, 4])
def test_end_of_step_sampled_loop_reaches_planned_end_of_step_dcm(fixture, k, request):
    """A perturbed DCM run at 1 kHz under EndOfStep (floor = one tick) ends on xi_{k+1}."""
    plan = request.getfixturevalue(fixture)
    rng = np.random.default_rng(10 + k)
    ctrl = EndOfStep(min_horizon=DT)
    xi0 = plan.dcm(plan.step_start(k)) + rng.uniform(-0.05, 0.05, size=2)
    xi_end = _simulate_step(ctrl, plan, k, xi0)
    np.testing.assert_allclose(xi_end, plan.dcm_at_step_start[k + 1], atol=1e-4)
    # Open loop, by contrast, lets the 5 cm error grow by e^(wT) ~ 84.
    drift = _simulate_step(OpenLoop(), plan, k, xi0) - plan.dcm_at_step_start[k + 1]
    assert np.linalg.norm(drift) > 0.5 * math.exp(OMEGA * T) * np.linalg.norm(
        xi0 - plan.dcm(plan.step_start(k))
    )


@pytest.mark.parametrize("fixture", ["plan", "plan_ds"])
def test_end_of_step_default_floor_holds_offset_and_stays_deadbeat(fixture, request):
    """With the default 0.02 s floor the held offset still lands the DCM on xi_{k+1}."""
    plan = request.getfixturevalue(fixture)
    ctrl = EndOfStep()
    e0 = np.array([0.03, -0.02])
    k = 1
    xi_end = _simulate_step(ctrl, plan, k, plan.dcm(plan.step_start(k)) + e0)
    np.testing.assert_allclose(xi_end, plan.dcm_at_step_start[k + 1], atol=1e-9)


def test_end_of_step_gain_is_bounded_by_the_floor(plan):
    """Inside the last min_horizon a fresh controller uses at most the floored gain."""
    ctrl = EndOfStep()
    b_min = math.exp(OMEGA * 0.02)
    for t in (0.99, 0.999, 1.0 - 1e-9):
        e = np.array([0.01, 0.0])
        fresh = EndOfStep()
        p = fresh.zmp(t, plan.dcm(t) + e, plan) - plan.zmp(t)
        np.testing.assert_allclose(p, b_min / (b_min - 1) * e, rtol=1e-9)
    assert ctrl.params(OMEGA)["b_min"] == pytest.approx(b_min)


def test_end_of_step_continuous_time_is_deadbeat(plan):
    """Integrated in continuous time (solve_ivp), EndOfStep puts the DCM on xi_{k+1} at t = T."""
    ctrl = EndOfStep(min_horizon=1e-9)
    k = 2
    t0, t1 = plan.step_start(k), plan.step_end(k)
    xi0 = plan.dcm(t0) + np.array([0.04, 0.03])
    # Stop 1 ms short: the remaining error must then be ~ e(t) ~ e0 w h.
    sol = solve_ivp(
        lambda t, xi: OMEGA * (xi - ctrl.zmp(t, xi, plan)),
        (t0, t1 - 1e-3), xi0, rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    err = np.linalg.norm(sol.y[:, -1] - plan.dcm(t1 - 1e-3))
    e0 = 0.05
    assert err == pytest.approx(e0 * (math.exp(OMEGA * T) - math.exp(OMEGA * (T - 1e-3)))
                                / (math.exp(OMEGA * T) - 1), rel=1e-5)  # fmt: skip


def test_end_of_step_finite_up_to_the_end_of_a_step(plan):
    """EndOfStep stays finite and bounded by the floored gain as t -> (k+1) T."""
    ctrl = EndOfStep()
    b_min = math.exp(OMEGA * ctrl.min_horizon)
    e = np.array([0.02, -0.01])
    for k in range(plan.n_steps):
        te = plan.step_end(k)
        for t in (te - 0.02, te - 1e-3, te - 1e-9, float(np.nextafter(te, 0.0)), te):
            p = ctrl.zmp(t, plan.dcm(t) + e, plan)
            assert np.all(np.isfinite(p))
            offset = np.linalg.norm(p - plan.zmp(t))
            assert offset <= b_min / (b_min - 1) * np.linalg.norm(e) * (1 + 1e-12)
    assert ctrl.horizon(plan.step_end(1) - 1e-6, plan) == ctrl.min_horizon
    assert ctrl.horizon(plan.step_start(1) + 0.25, plan) == pytest.approx(0.75)


@pytest.mark.parametrize("ctrl", [EndOfStep(), Tracking()])
def test_after_t_end_target_is_dcm_end(ctrl, plan):
    """After the plan ends both controllers pull a perturbed DCM onto dcm_end."""
    xi = plan.dcm_end + np.array([0.03, -0.04])
    t = plan.t_end
    for i in range(500):
        xi = dcm_propagate(xi, ctrl.zmp(t + i * DT, xi, plan), OMEGA, DT)
    np.testing.assert_allclose(xi, plan.dcm_end, atol=1e-6)


# ------------------------------------------------------------------- tracking


@pytest.mark.parametrize("b", [1.05, 1.1, 1.5, 3.0])
def test_tracking_is_first_order_lag_in_continuous_time(b):
    """On a constant reference the tracking loop's DCM error decays as exp(-w t/(b-1))."""
    still = DcmPlan([(0.0, 0.0), (0.0, 0.0)], T, OMEGA)  # DCM reference constant at 0
    ctrl = Tracking(b)
    e0 = np.array([0.05, -0.03])
    ts = np.linspace(0.0, 0.1, 21)
    sol = solve_ivp(
        lambda t, xi: OMEGA * (xi - ctrl.zmp(t, xi, still)),
        (0.0, 0.1), e0, t_eval=ts, rtol=1e-12, atol=1e-15,
    )  # fmt: skip
    expected = e0[:, None] * np.exp(-OMEGA * ts / (b - 1.0))
    np.testing.assert_allclose(sol.y, expected, rtol=1e-8, atol=1e-14)


def test_tracking_sampled_loop_close_to_the_lag(plan):
    """At 1 kHz (zero-order hold) the tracking loop after t_end follows the same lag to 1 %."""
    ctrl = Tracking(1.1)
    e0 = np.array([0.05, -0.03])
    xi = plan.dcm_end + e0
    rate = OMEGA / (1.1 - 1.0)
    worst = 0.0
    for i in range(1, 201):
        t = plan.t_end + (i - 1) * DT
        xi = dcm_propagate(xi, ctrl.zmp(t, xi, plan), OMEGA, DT)
        expected = e0 * math.exp(-rate * i * DT)
        worst = max(worst, float(np.max(np.abs(xi - plan.dcm_end - expected))))
    assert worst < 0.01 * np.max(np.abs(e0))


def test_tracking_is_eq17_literally(plan_ds):
    """Tracking returns (xi_ref(t + dT) - b xi_m)/(1 - b) with dT = ln(b)/w."""
    ctrl = Tracking(1.2)
    dT = math.log(1.2) / OMEGA
    assert ctrl.lookahead(OMEGA) == pytest.approx(dT)
    rng = np.random.default_rng(3)
    for t in rng.uniform(-0.5, plan_ds.t_end + 0.5, size=30):
        xi_m = rng.normal(size=2) * 0.3
        expected = (plan_ds.dcm(t + dT) - 1.2 * xi_m) / (1 - 1.2)
        np.testing.assert_allclose(ctrl.zmp(t, xi_m, plan_ds), expected, rtol=1e-12)


def test_tracking_follows_moving_reference_without_lag(plan_ds):
    """Started on the plan, the 1 kHz tracking loop stays on the planned DCM through a step."""
    ctrl = Tracking()
    k = 3
    xi_end = _simulate_step(ctrl, plan_ds, k, plan_ds.dcm(plan_ds.step_start(k)))
    # Small residual only from the ZMP ramp seen dT ahead (and its zero-order hold).
    np.testing.assert_allclose(xi_end, plan_ds.dcm_at_step_start[k + 1], atol=1e-3)


def test_tracking_on_plan_leaves_planned_zmp_only_within_dt_of_a_switch(plan):
    """On the nominal paper plan, tracking deviates from p_ref only in the last dT of a step."""
    ctrl = Tracking()
    dT = ctrl.lookahead(OMEGA)
    for t in np.arange(0.0, plan.t_end, 0.0025):
        off = np.linalg.norm(ctrl.zmp(t, plan.dcm(t), plan) - plan.zmp(t))
        if plan.time_to_step_end(t) > dT + 1e-9:
            assert off < 1e-11
        elif plan.step_index(t) < plan.n_steps - 1 and plan.time_to_step_end(t) < dT - 1e-3:
            assert off > 1e-3  # it already reacts to the next footprint


# ------------------------------------------------------------ params, factory


def test_params_are_json_and_resolved():
    """params() names the kind and every resolved parameter, and serialises to JSON."""
    assert OpenLoop().params() == {"kind": "open_loop"}
    assert OpenLoop().params(OMEGA) == {"kind": "open_loop"}
    assert EndOfStep().params() == {"kind": "end_of_step", "min_horizon": 0.02}
    eos = EndOfStep(0.05).params(OMEGA)
    assert eos["b_min"] == pytest.approx(math.exp(OMEGA * 0.05))
    assert Tracking().params() == {"kind": "tracking", "b": 1.1}
    trk = Tracking(1.1).params(OMEGA)
    assert trk["dT"] == pytest.approx(math.log(1.1) / OMEGA)
    assert trk["rate"] == pytest.approx(OMEGA / 0.1)
    for ctrl in (OpenLoop(), EndOfStep(), Tracking()):
        for omega in (None, OMEGA):
            params = ctrl.params(omega)
            assert params["kind"] == ctrl.kind
            assert json.loads(json.dumps(params)) == params


def test_make_controller_builds_every_kind():
    """make_controller returns the right class for every kind, honouring parameters."""
    assert CONTROLLER_KINDS == ("open_loop", "end_of_step", "tracking")
    for kind in CONTROLLER_KINDS:
        ctrl = make_controller(kind)
        assert ctrl.kind == kind
        assert isinstance(ctrl, ZmpController)
    assert isinstance(make_controller("open_loop"), OpenLoop)
    assert make_controller("end_of_step", min_horizon=0.03).min_horizon == 0.03
    assert make_controller("tracking", b=1.3).b == 1.3
    assert "Tracking(b=1.3)" == repr(make_controller("tracking", b=1.3))


def test_make_controller_unknown_kind():
    """An unknown kind is a ValueError naming it and the allowed kinds."""
    with pytest.raises(ValueError, match="'pid'") as info:
        make_controller("pid")
    for kind in CONTROLLER_KINDS:
        assert kind in str(info.value)


@pytest.mark.parametrize(
    ("kind", "params", "match"),
    [
        ("tracking", {"b": 1.0}, "b"),
        ("tracking", {"b": 0.5}, "b"),
        ("tracking", {"b": math.nan}, "b"),
        ("tracking", {"b": math.inf}, "b"),
        ("tracking", {"b": "big"}, "b"),
        ("end_of_step", {"min_horizon": 0.0}, "min_horizon"),
        ("end_of_step", {"min_horizon": -0.01}, "min_horizon"),
        ("end_of_step", {"min_horizon": math.nan}, "min_horizon"),
        ("tracking", {"min_horizon": 0.02}, "min_horizon"),
        ("end_of_step", {"b": 1.1}, "does not take b"),
        ("open_loop", {"b": 1.1}, "no parameters"),
    ],
)
def test_make_controller_bad_parameters(kind, params, match):
    """Invalid or unknown parameters are a ValueError that names them."""
    with pytest.raises(ValueError, match=match):
        make_controller(kind, **params)


def test_constructors_validate_directly():
    """Building the classes directly validates like the factory does."""
    with pytest.raises(ValueError, match="b"):
        Tracking(1.0)
    with pytest.raises(ValueError, match="min_horizon"):
        EndOfStep(0.0)
