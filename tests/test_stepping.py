"""Tests of biped_dcm.stepping: the adapter's QP against its closed form, its limits,
the re-made plan against the backward recursion, the re-aimed swing, and the point
mass stepping out of pushes its ankle cannot catch."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from biped_dcm.loop import n_ticks_for, run_scenario
from biped_dcm.planner import DcmPlan
from biped_dcm.recording.null import NullRecorder
from biped_dcm.results import evaluate, summarize
from biped_dcm.scenario import ROBOT_MAX_STEP, PushSpec, parse_scenario
from biped_dcm.stepping.adapter import SPAN_SIDES, SecondStep, StepAdapter, StepProblem
from biped_dcm.stepping.replan import adapted_plan, heading, lateral_side, shifted_footprints
from biped_dcm.stepping.settings import LEG_SPAN, SteppingSpec
from biped_dcm.swing import RetargetedSwing, SwingTrajectory

OMEGA = 4.149
SECTION4 = np.array([(0.0, 0.0), (0.3, 0.3), (0.6, 0.0), (0.9, 0.3), (1.2, 0.0)])
ON = SteppingSpec(enabled=True)
#: Limits far away: the closed-form checks' cases with no constraint active.
WIDE = SteppingSpec(
    enabled=True,
    step_length_forward=LEG_SPAN,
    step_length_backward=LEG_SPAN,
    width_min=1e-3,
    width_max=LEG_SPAN,
    swing_speed_max=100.0,
)


def _problem(rng, **over) -> StepProblem:
    stance = np.array([0.3, 0.3])
    t_nom = rng.uniform(0.2, 0.7)
    values = dict(
        stance=stance,
        side=-1.0,
        dcm=stance + rng.uniform([-0.05, -0.15], [0.25, 0.05]),
        cop=stance + rng.uniform(-0.03, 0.03, 2),
        swing=np.array([0.0, 0.0]) + rng.uniform(0.0, 0.4, 2) * [1.0, 0.0],
        footprint_nominal=np.array([0.6, 0.0]),
        offset_nominal=np.array([-0.03, 0.04]) + rng.uniform(-0.02, 0.02, 2),
        time_nominal=t_nom,
        time_min=rng.uniform(0.02, t_nom),
        time_max=t_nom,
    )
    values.update(over)
    return StepProblem(**values)


def _closed_form(spec: SteppingSpec, p: StepProblem) -> np.ndarray:
    """The equality-constrained QP in its five variables (u, tau, b), solved from its
    KKT system: min w_u |u - u_n|^2 + w_t (tau - tau_n)^2 + w_b |b - b_n|^2 subject to
    gamma u + b - beta tau (xi - c) = gamma c (beta = gamma = 1 without a double support:
    u + b = c + tau (xi - c)). Returns (u_x, u_y, tau, b_x, b_y)."""
    beta, gamma = StepAdapter(spec, OMEGA).offset_map(p.double_support)
    e = beta * (p.dcm - p.cop)
    H = np.diag([spec.weight_step] * 2 + [spec.weight_time] + [spec.weight_offset] * 2)
    g = np.concatenate(
        [
            spec.weight_step * p.footprint_nominal,
            [spec.weight_time * math.exp(OMEGA * p.time_nominal)],
            spec.weight_offset * p.offset_nominal,
        ]
    )
    A = np.array([[gamma, 0.0, -e[0], 1.0, 0.0], [0.0, gamma, -e[1], 0.0, 1.0]])
    K = np.block([[H, A.T], [A, np.zeros((2, 2))]])
    return np.linalg.solve(K, np.concatenate([g, gamma * p.cop]))[:5]


def _rk4(f, y, length: float, n: int) -> np.ndarray:
    """y(length) of y' = f(s, y) from y(0) = ``y``, by ``n`` RK4 steps."""
    y = np.array(y, dtype=float)
    h = length / n
    for i in range(n):
        s = i * h
        k1 = f(s, y)
        k2 = f(s + 0.5 * h, y + 0.5 * h * k1)
        k3 = f(s + 0.5 * h, y + 0.5 * h * k2)
        k4 = f(s + h, y + h * k3)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def _dcm_through_the_ramp(xi0, c, u, t_left: float, d: float, n: int = 2000) -> np.ndarray:
    """RK4 integration of xi' = w (xi - p): p = c for ``t_left``, then from c to u linearly
    over ``d``; each piece on its own grid (RK4 loses its order across the kink)."""
    xi = np.array(xi0, dtype=float)
    for length, ramp in ((t_left, False), (d, True)):
        if length <= 0.0:
            continue

        def f(s: float, xi, ramp: bool = ramp, length: float = length) -> np.ndarray:
            return OMEGA * (xi - (c + (u - c) * (s / length) if ramp else c))

        xi = _rk4(f, xi, length, n)
    return xi


def test_offset_map_matches_the_integrated_dcm_through_the_double_support():
    """b = beta tau (xi - c) + gamma (c - u) is the DCM at the end of a double support
    (CoP from c to u linearly over D) less u, against RK4 integration of xi' = w (xi - p)
    from the CoP held at c for T_left, then the ramp."""
    adapter = StepAdapter(ON, OMEGA)
    rng = np.random.default_rng(11)
    for d in (0.0, 0.05, 0.2, 0.35):
        beta, gamma = adapter.offset_map(d)
        for _ in range(5):
            xi0, c, u = rng.uniform(-0.3, 0.3, (3, 2))
            t_left = rng.uniform(0.05, 0.6)
            xi = _dcm_through_the_ramp(xi0, c, u, t_left, d)
            tau = math.exp(OMEGA * t_left)
            np.testing.assert_allclose(beta * tau * (xi0 - c) + gamma * (c - u), xi - u, atol=1e-8)


@pytest.mark.parametrize("double_support", [0.0, 0.2])
def test_qp_equals_its_closed_form_where_no_constraint_is_active(double_support):
    """With limits far away the QP's answer is the KKT solution of the 5-variable
    problem (independent of the adapter's elimination of b); the case is checked to
    have no constraint active."""
    adapter = StepAdapter(WIDE, OMEGA)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(50):
        p = _problem(
            rng,
            time_min=0.01,
            time_max=2.0,
            swing=np.array([0.6, 0.0]),
            double_support=double_support,
        )
        x = _closed_form(WIDE, p)
        low, high = adapter.box(p.stance, p.side)
        tau_lo, tau_hi = adapter.tau_bounds(p.time_min, p.time_max)
        inside = np.all(x[:2] > low + 1e-6) and np.all(x[:2] < high - 1e-6)
        if not (inside and tau_lo * 1.001 < x[2] < tau_hi * 0.999):
            continue
        d = adapter.solve(p)
        np.testing.assert_allclose(d.footprint, x[:2], atol=1e-9)
        np.testing.assert_allclose(d.tau, x[2], rtol=1e-9)
        beta, gamma = adapter.offset_map(double_support)
        e = p.dcm - p.cop
        np.testing.assert_allclose(d.offset, p.cop + d.tau * e - d.footprint, atol=1e-12)
        end = beta * d.tau * e + gamma * (p.cop - d.footprint)
        np.testing.assert_allclose(end, x[3:], atol=1e-9)
        # The decision's cost is J at the KKT solution (what the stage compares).
        nominal = [*p.footprint_nominal, math.exp(OMEGA * p.time_nominal), *p.offset_nominal]
        weights = [WIDE.weight_step] * 2 + [WIDE.weight_time] + [WIDE.weight_offset] * 2
        np.testing.assert_allclose(d.cost, np.sum(weights * (x - nominal) ** 2), rtol=1e-7)
        checked += 1
    assert checked >= 20


def _com_at_touchdown(com, dcm, cop, t_left: float, n: int = 400) -> np.ndarray:
    """RK4 of the LIP with the CoP held: x' = w (xi - x), xi' = w (xi - c), over t_left."""
    c = np.asarray(cop, dtype=float)

    def f(s: float, y) -> np.ndarray:
        x, xi = y[:2], y[2:]
        return np.concatenate([OMEGA * (xi - x), OMEGA * (xi - c)])

    return _rk4(f, np.concatenate([com, dcm]), t_left, n)[:2]


def test_limits_never_violated_on_random_problems():
    """Step box, width (never across the stance foot), shortest and longest time, and
    the true (not linearised) swing speed bound and the reach ahead of the COM at the
    touch-down (the COM integrated by RK4) hold on every solved random case; the
    touch-down condition (1) holds."""
    adapter = StepAdapter(ON, OMEGA)
    rng = np.random.default_rng(11)
    solved = reaching = 0
    for _ in range(500):
        side = rng.choice([-1.0, 1.0])
        p = _problem(rng, side=side)
        dcm = p.stance + rng.uniform(-0.4, 0.4, 2)
        p = dataclasses.replace(
            p,
            footprint_nominal=p.stance + [0.3, side * 0.3],
            swing=p.stance + [rng.uniform(-0.3, 0.1), side * 0.3],
            dcm=dcm,
            double_support=rng.choice([0.0, 0.2]),
            com=rng.choice([None, 1]) and dcm - rng.uniform([0.0, -0.1], [0.6, 0.1]),
        )
        try:
            d = adapter.solve(p)
        except ValueError:
            continue
        solved += 1
        u = d.footprint - p.stance
        tol = 1e-9
        assert -ON.step_length_backward - tol <= u[0] <= ON.step_length_forward + tol
        assert ON.width_min - tol <= side * u[1] <= ON.width_max + tol
        assert p.time_min - 1e-9 <= d.time_left <= p.time_max + 1e-9
        reach = ON.swing_speed_max * d.time_left
        assert np.all(np.abs(d.footprint - p.swing) <= reach + 1e-9)
        np.testing.assert_allclose(
            d.footprint + d.offset, p.cop + d.tau * (p.dcm - p.cop), atol=1e-12
        )
        if p.com is not None:
            x_td = _com_at_touchdown(p.com, p.dcm, p.cop, d.time_left)
            ahead = d.footprint[0] - x_td[0]  # the walking direction is +x here
            assert ahead <= ON.reach_ahead + 1e-7
            reaching += ahead > ON.reach_ahead - 1e-3
    assert solved >= 400
    assert reaching >= 10  # the reach bound was active (to within 1 mm) in some cases


def _horizontal_end(swing, t0: float, t1: float) -> float:
    """The first time in [t0, t1] [s] from which ``swing`` no longer moves horizontally
    (its position at rest at its end), found on a 0.1 ms grid."""
    ts = np.arange(t0, t1 + 1e-4, 1e-4)
    moving = [float(np.hypot(*swing.sample(t).velocity[:2])) > 1e-12 for t in ts]
    last = max((i for i, m in enumerate(moving) if m), default=-1)
    return float(ts[min(last + 1, len(ts) - 1)])


def test_speed_bound_holds_on_the_re_aimed_swing():
    """The swing speed bound as the re-aimed sole flies it: a swing lifted off at 0 and
    re-aimed at ``e`` s at the adapter's footprint and touch-down ends its horizontal
    motion at 85 % of the re-timed swing (no sooner than halfway through the time left,
    RetargetedSwing); its horizontal displacement per axis over that time is at most
    ``swing_speed_max`` times it, whichever branch binds. And the bound was active."""
    adapter = StepAdapter(ON, OMEGA)
    rng = np.random.default_rng(21)
    checked = tight = 0
    for _ in range(150):
        e = rng.uniform(0.05, 0.6)
        start = np.array([0.0, 0.0, 0.0])
        nominal = SwingTrajectory(start, np.array([0.6, 0.0, 0.0]), 0.0, 0.8, 0.05, 0.85)
        now = nominal.sample(e).position
        p = _problem(
            rng,
            swing=now[:2],
            dcm=np.array([0.3, 0.3]) + rng.uniform([0.0, -0.3], [0.4, 0.0]),
            time_nominal=0.8 - e,
            time_max=0.8 - e,
            time_min=max(0.2 - e, 0.02),
            swing_elapsed=e,
            horizontal_fraction=0.85,
        )
        try:
            d = adapter.solve(p)
        except ValueError:
            continue
        t_td = e + d.time_left
        re_aimed = RetargetedSwing(nominal, e, np.array([*d.footprint, 0.0]), t_td)
        t_h = _horizontal_end(re_aimed, e, t_td) - e
        moved = np.abs(d.footprint - now[:2])
        assert np.all(moved <= ON.swing_speed_max * (t_h + 1e-4) + 1e-9), (moved, t_h)
        checked += 1
        tight += float(np.max(moved)) > 0.98 * ON.swing_speed_max * t_h
    assert checked >= 100
    assert tight >= 10


def _recursion(footsteps, times, w, xi_end):
    """Eq. 12 by hand for single support: xi_k = p_k + e^(-w T_k) (xi_{k+1} - p_k)."""
    xi = [np.asarray(xi_end, dtype=float)]
    for p, T in zip(footsteps[::-1], times[::-1], strict=True):
        xi.append(p + math.exp(-w * T) * (xi[-1] - p))
    return np.array(xi[::-1])


def test_replanned_plan_follows_the_backward_recursion():
    """The re-made plan's DCM at every step start is eq. 12 over its new footprints and
    step times; the footprints after the adapted one shift (no swing longer than the
    legs span, no step longer than the plan's); the times of the other steps are kept."""
    plan = DcmPlan(SECTION4, 1.0, OMEGA)
    new = adapted_plan(plan, 1, np.array([0.75, 0.05]), 1.62, ON)
    assert new.step_times.tolist() == pytest.approx([1.0, 0.62, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(new.footsteps[:2], SECTION4[:2])
    np.testing.assert_allclose(new.footsteps[2], [0.75, 0.05])
    # Half the shift, (0.975, 0.325), would make the swing from footprint 1 longer than
    # the legs span: it stops there.
    dy = 0.325 - SECTION4[1][1]
    np.testing.assert_allclose(new.footsteps[3], [SECTION4[1][0] + math.sqrt(0.36 - dy**2), 0.325])
    np.testing.assert_allclose(new.footsteps[-1], SECTION4[-1])
    # A push backward: the footprint after the adapted one, shifted by half of it, would
    # be 0.45 m ahead of it; it stops at the plan's 0.3 m step.
    back = shifted_footprints(SECTION4, 1, np.array([0.3, 0.0]), ON)
    np.testing.assert_allclose(back[3], [0.6, 0.3])
    xi = _recursion(new.footsteps, new.step_times, OMEGA, new.footsteps[-1])
    np.testing.assert_allclose(new.dcm_at_step_start, xi, atol=1e-12)
    assert new.step_start(2) == pytest.approx(1.62)
    # Mid-step the in-step DCM (eq. 14) continues it.
    t = 1.3
    np.testing.assert_allclose(
        new.dcm(t), new.footsteps[1] + math.exp(OMEGA * (t - 1.0)) * (xi[1] - new.footsteps[1])
    )


def test_shifted_footprints_stay_inside_the_step_limits():
    rng = np.random.default_rng(5)
    for _ in range(200):
        u = SECTION4[1] + [rng.uniform(-0.25, 0.5), -rng.uniform(0.15, 0.38)]
        fp = shifted_footprints(SECTION4, 1, u, ON)
        for j in range(3, len(fp)):
            step = fp[j] - fp[j - 1]
            assert -ON.step_length_backward - 1e-12 <= step[0] <= ON.step_length_forward + 1e-12
            if j == 3:  # the step right after the adapted one: no longer than the plan's
                assert step[0] <= SECTION4[j][0] - SECTION4[j - 1][0] + 1e-12
            assert ON.width_min - 1e-12 <= abs(step[1]) <= ON.width_max + 1e-12
            assert np.hypot(*(fp[j] - fp[j - 2])) <= LEG_SPAN + 1e-12  # the swing onto j


def test_leg_span_is_the_plan_bound():
    assert LEG_SPAN == ROBOT_MAX_STEP


def test_retargeted_swing_is_smooth_and_lands_on_the_new_footprint():
    first = SwingTrajectory(np.zeros(3), np.array([0.6, 0.0, 0.0]), 1.2, 0.8, 0.05, 0.85)
    t_now = 1.5
    new = RetargetedSwing(first, t_now, np.array([0.8, 0.1, 0.0]), 1.85)
    a, b = first.sample(t_now), new.sample(t_now)
    np.testing.assert_allclose(b.position, a.position, atol=1e-12)
    np.testing.assert_allclose(b.velocity, a.velocity, atol=1e-12)
    np.testing.assert_allclose(new.sample(1.85 - 1e-9).position, [0.8, 0.1, 0.0], atol=1e-6)
    ts = np.linspace(t_now, 1.85, 400)
    z = np.array([new.sample(t).position[2] for t in ts])
    assert z.min() >= -1e-9
    assert z.max() == pytest.approx(first.apex_height, abs=2e-3)
    # Finite differences of the position match the reported velocity.
    h = 1e-6
    for t in (1.55, 1.7, 1.8):
        fd = (new.sample(t + h).position - new.sample(t - h).position) / (2 * h)
        np.testing.assert_allclose(fd, new.sample(t).velocity, atol=1e-5)
    # Its horizontal motion ends at horizontal_end (the sole then only comes down: the
    # whole-body QP's settled swing), moving until then.
    end = new.horizontal_end
    assert t_now < end < 1.85
    assert np.hypot(*new.sample(end - 0.01).velocity[:2]) > 0.01
    for t in (end, end + 0.01, 1.85 - 1e-6):
        np.testing.assert_array_equal(new.sample(t).position[:2], [0.8, 0.1])
        np.testing.assert_array_equal(new.sample(t).velocity[:2], [0.0, 0.0])


LIP_WALK = """
name = "lip_step"
backend = "lip"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0], [0.9, 0.3], [1.2, 0.0]]
step_time = 1.0
double_support = 0.2
[controller]
kind = "{kind}"
clamp_zmp = true
[stepping]
enabled = {enabled}
"""


def _lip_run(
    kind: str,
    impulse: float,
    angle: float,
    start: float,
    enabled: bool,
    horizon: int = 2,
    extra: str = "",
):
    text = LIP_WALK.format(kind=kind, enabled=str(enabled).lower()) + f"horizon = {horizon}\n"
    text += extra
    sc = parse_scenario(tomllib.loads(text))
    a = math.radians(angle)
    push = PushSpec(start, 0.1, (10 * impulse * math.cos(a), 10 * impulse * math.sin(a)))
    sc = dataclasses.replace(sc, pushes=(push,))
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    return log, evaluate(summarize(log), log)


@pytest.mark.parametrize("kind", ["end_of_step", "tracking"])
@pytest.mark.parametrize("start", [1.4, 1.7])
@pytest.mark.parametrize("angle", [0.0, 90.0, 180.0, 270.0])
def test_a_2_Ns_push_moves_no_footprint_more_than_20_mm(kind, start, angle):
    log, result = _lip_run(kind, 2.0, angle, start, True)
    assert not log.fell
    assert result["metrics"]["step_adjustment_max"] <= 0.02
    assert result["pushes"][0]["recovered_at"] is not None


@pytest.mark.parametrize("horizon", [1, 2])
@pytest.mark.parametrize("kind", ["end_of_step", "tracking"])
def test_the_point_mass_steps_out_of_a_push_its_ankle_cannot_catch(kind, horizon):
    """15 N s forward at 40 % of the second step: a fall with the plan's footprints, a
    recovery with step adjustment. The walk ends standing with the DCM on its last
    footprint, which the last steps may have placed short of the plan's (the robot comes
    out of the recovery slower than planned and the adapter places the feet under its
    DCM: measured 1 to 18 mm short), never beyond it."""
    log, _ = _lip_run(kind, 15.0, 0.0, 1.4, False)
    assert log.fell
    log, result = _lip_run(kind, 15.0, 0.0, 1.4, True, horizon)
    assert not log.fell
    assert result["pushes"][0]["recovered_at"] is not None
    assert result["metrics"]["step_adjustment_max"] > 0.05
    short = SECTION4[-1][0] - log.plan.footsteps[-1][0]
    assert 0.0 <= short <= 0.03
    assert abs(log.plan.footsteps[-1][1] - SECTION4[-1][1]) <= 0.05
    assert log.plan.step_times[1] < 1.0
    assert result["metrics"]["dcm_error_final"] < 0.01
    np.testing.assert_allclose(log.plan.dcm_end, log.plan.footsteps[-1], atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 90.0, 180.0, 270.0])
def test_a_2_Ns_push_shortens_no_double_support(angle):
    """``double_support_min``: the ankle catches a 2 N s push, nothing is decided, every
    step keeps the plan's double support (and footprints)."""
    log, result = _lip_run("tracking", 2.0, angle, 1.4, True)  # the default, 0.05 s
    assert result["metrics"]["step_adjustment_max"] <= 0.02
    assert [s["double_support"] for s in result["steps"]] == [0.0, 0.2, 0.2, 0.2, 0.2]
    assert result["stepping"]["double_support_min"] == 0.05


def test_a_shorter_double_support_after_an_adapted_step_catches_a_larger_push():
    """End-of-step, 20 N s forward at 40 % of the second step: the point mass falls with
    the plan's 0.2 s double support after the adapted touch-down and recovers with
    ``double_support_min = 0.05`` (measured margins 19.5 and 24.25 N s), the adapted
    step's double support 0.05 s and the plan's elsewhere until the next decision."""
    off = "double_support_min = 0.2\n"  # the plan's: no shorter candidate
    log, result = _lip_run("end_of_step", 20.0, 0.0, 1.4, True, extra=off)
    assert log.fell
    assert result["stepping"]["double_support_min"] == 0.2
    log, result = _lip_run("end_of_step", 20.0, 0.0, 1.4, True)  # the default, 0.05 s
    assert result["stepping"]["double_support_min"] == 0.05
    assert not log.fell
    assert result["pushes"][0]["recovered_at"] is not None
    ds = [s["double_support"] for s in result["steps"]]
    assert ds[0] == 0.0 and ds[1] == 0.2 and ds[2] == 0.05, ds
    assert all(d in (0.05, 0.2) for d in ds[3:]), ds
    np.testing.assert_allclose(log.plan.double_supports, ds)


@pytest.mark.parametrize(
    ("angle", "impulse", "start"), [(90.0, 4.0, 1.4), (90.0, 6.0, 1.7), (270.0, 4.0, 1.7)]
)
def test_a_push_the_plans_double_support_absorbs_keeps_it(angle, impulse, start):
    """End-of-step, sideways at 40 % or 70 % of the second step: the adapter moves the
    footprint (measured 30 to 112 mm) and at every decision the plan's 0.2 s double
    support costs less than ``double_support_min = 0.05``: the run keeps every double
    support and places the feet exactly where the run without the option does."""
    extra = "double_support_min = 0.2\n"  # the plan's: no shorter candidate
    log0, result0 = _lip_run("end_of_step", impulse, angle, start, True, extra=extra)
    log, result = _lip_run("end_of_step", impulse, angle, start, True)  # 0.05 s
    assert not log.fell
    assert result["metrics"]["step_adjustment_max"] > 0.02
    assert [s["double_support"] for s in result["steps"]] == [0.0, 0.2, 0.2, 0.2, 0.2]
    np.testing.assert_array_equal(log.plan.footsteps, log0.plan.footsteps)
    assert result["metrics"]["step_adjustment_max"] == result0["metrics"]["step_adjustment_max"]


def test_the_short_double_support_where_it_costs_less_moves_the_step_less():
    """End-of-step, 8 N s forward at 40 % of the second step: the short ramp is the
    cheaper decision, the adapted step gets it and moves less than with the plan's
    double support alone (measured 41.5 against 59.4 mm)."""
    _, result0 = _lip_run("end_of_step", 8.0, 0.0, 1.4, True, extra="double_support_min = 0.2\n")
    log, result = _lip_run("end_of_step", 8.0, 0.0, 1.4, True)  # the default, 0.05 s
    assert not log.fell
    assert [s["double_support"] for s in result["steps"]][:3] == [0.0, 0.2, 0.05]
    moved, moved0 = (r["metrics"]["step_adjustment_max"] for r in (result, result0))
    assert 0.0 < moved < moved0


class _KeepingRecorder(NullRecorder):
    """A NullRecorder that keeps its channels by entity."""

    def __init__(self, n_ticks, dt):
        super().__init__(n_ticks, dt)
        self.rows = {}

    def channel(self, entity, dim, kind="scalars", names=None, every=1, radius=0.01, **style):
        self.rows[entity] = super().channel(entity, dim, kind, names, every, radius)
        return self.rows[entity]


def test_the_recording_draws_adapted_footprints_region_and_swing():
    """The stepping channels: the footprints move from the planned to the adapted ones,
    the step box and the predicted touch-down DCM appear once the adapter decided, and
    the swing path ends on the adapted footprint."""
    text = LIP_WALK.format(kind="tracking", enabled="true")
    sc = dataclasses.replace(
        parse_scenario(tomllib.loads(text)), pushes=(PushSpec(1.4, 0.1, (150.0, 0.0)),)
    )
    rec = _KeepingRecorder(n_ticks_for(sc), sc.sim.dt)
    log = run_scenario(sc, rec)
    fp = rec.rows["world/stepping/footprints"]
    np.testing.assert_allclose(fp[0].reshape(-1, 3)[:, :2], SECTION4)
    last = fp[(log.ticks - 1) // 10 * 10].reshape(-1, 3)[:, :2]
    np.testing.assert_allclose(last, log.plan.footsteps)
    assert not np.allclose(last, SECTION4)
    region = rec.rows["world/stepping/region"]
    assert np.isfinite(region[1400:2000]).any() and np.isnan(region[:1400]).all()
    capture = rec.rows["world/stepping/capture"]
    assert np.isfinite(capture[1400:2000]).any() and np.isnan(capture[:1400]).all()
    swing = rec.rows["world/stepping/swing"]
    k_td = int(round(log.plan.step_end(1) / sc.sim.dt)) // 10 * 10 - 10
    assert np.linalg.norm(swing[k_td, :2] - log.plan.footsteps[2]) < 0.05


def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def test_the_adapter_follows_the_walking_direction():
    """The same problem turned by an angle (every point, and the heading from +x) gives
    the same decision turned by it: the step box and the speed bound are in the walking
    frame, not the world's."""
    adapter = StepAdapter(ON, OMEGA)
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(300):
        p = _problem(rng)
        R = _rotation(rng.uniform(-math.pi, math.pi))
        turned = dataclasses.replace(
            p,
            **{f: R @ getattr(p, f) for f in ("stance", "dcm", "cop", "swing")},
            footprint_nominal=R @ p.footprint_nominal,
            offset_nominal=R @ p.offset_nominal,
            heading=R @ np.array([1.0, 0.0]),
        )
        try:
            d = adapter.solve(p)
        except ValueError:
            continue
        e = adapter.solve(turned)
        np.testing.assert_allclose(e.footprint, R @ d.footprint, atol=1e-7)
        assert e.time_left == pytest.approx(d.time_left, abs=1e-7)
        compared += 1
    assert compared >= 250


def test_shifted_footprints_follow_the_walking_direction():
    """A plan walking in another direction: its heading is that direction, the swing
    side is the same, and a shift turned with it gives the turned footprints."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        R = _rotation(rng.uniform(-math.pi, math.pi))
        turned = SECTION4 @ R.T
        for k in range(len(SECTION4) - 1):
            np.testing.assert_allclose(heading(turned, k), R @ [1.0, 0.0], atol=1e-12)
            assert lateral_side(turned, k) == lateral_side(SECTION4, k)
        u = SECTION4[1] + [rng.uniform(-0.25, 0.5), -rng.uniform(0.15, 0.38)]
        expected = shifted_footprints(SECTION4, 1, u, ON) @ R.T
        np.testing.assert_allclose(shifted_footprints(turned, 1, R @ u, ON), expected, atol=1e-9)


# ---------------------------------------------------------------- two-step horizon


def _second(rng, p: StepProblem, **over) -> SecondStep:
    """The step after ``p``'s: footprint after next 0.3 m ahead of u_nom on the other
    side, the section-4 gait's step (1 s, 0.2 s double support)."""
    values = dict(
        footprint_nominal=p.footprint_nominal + [0.3, -p.side * 0.3],
        offset_nominal=np.array([-0.1, p.side * 0.1]) + rng.uniform(-0.03, 0.03, 2),
        duration=1.0,
        double_support=0.2,
        stance=p.stance,
        side=-p.side,
        heading=np.array([1.0, 0.0]),
        ahead=0.3,
    )
    values.update(over)
    return SecondStep(**values)


def test_second_step_map_is_the_plans_recursion():
    """xi2 = A xi1 + B u1 + (1 - A - B) p, the adapter's forward map over the next
    step (double-support ramp, then single support), against the planner's backward
    recursion on random footprints, durations and double supports."""
    adapter = StepAdapter(ON, OMEGA)
    rng = np.random.default_rng(7)
    for _ in range(50):
        D = rng.choice([0.0, rng.uniform(0.05, 0.3)])
        times = rng.uniform(D + 0.2, 1.2, 5)
        fp = SECTION4 + rng.uniform(-0.1, 0.1, SECTION4.shape)
        plan = DcmPlan(fp, 1.0, OMEGA, double_support=D, step_times=times)
        for k in range(3):
            q = SecondStep(fp[k + 2], np.zeros(2), times[k + 1], D, fp[k], 1.0, fp[0], 0.3)
            A, B = adapter.second_step_map(q)
            xi2 = A * plan.dcm_at_step_start[k + 1] + B * fp[k + 1] + (1 - A - B) * fp[k]
            np.testing.assert_allclose(xi2, plan.dcm_at_step_start[k + 2], atol=1e-9)


def _two_step_cost_terms(adapter: StepAdapter, p: StepProblem) -> tuple[np.ndarray, np.ndarray]:
    """The two-step cost's diagonal weights and nominal values over the nine variables
    (u1, tau, b1, u2, b2): J = sum(weights * (x - nominal)^2)."""
    s, q = adapter.spec, p.second
    A = adapter.second_step_map(q)[0]
    weights = np.array(
        [s.weight_step] * 2
        + [s.weight_time]
        + [s.weight_offset] * 2
        + [s.weight_step_next] * 2
        + [s.weight_offset_next / A**2] * 2
    )
    nominal = np.concatenate(
        [
            p.footprint_nominal,
            [math.exp(OMEGA * p.time_nominal)],
            p.offset_nominal,
            q.footprint_nominal,
            q.offset_nominal,
        ]
    )
    return weights, nominal


def _two_step_closed_form(adapter: StepAdapter, p: StepProblem) -> np.ndarray:
    """The equality-constrained two-step QP in its nine variables (u1, tau, b1, u2,
    b2), solved from its KKT system: min w_u |u1 - u1_n|^2 + w_t (tau - tau_n)^2 +
    w_b |b1 - b1_n|^2 + w_u2 |u2 - u2_n|^2 + w_b2 |b2 - b2_n|^2 / A^2 subject to
    gamma u1 + b1 - E tau e = gamma c and
    b2 + gamma u2 - (E B - E + gamma) u1 - E A tau e = E A c + E (1 - A - B) p
    (the offsets at the end of the double supports after the touch-downs; E = gamma = 1
    without them: u1 + b1 - tau e = c, b2 + u2 - B u1 - A tau e = A c + (1 - A - B) p)."""
    q = p.second
    A, B = adapter.second_step_map(q)
    E, gamma = adapter.offset_map(p.double_support)
    e = p.dcm - p.cop
    weights, nominal = _two_step_cost_terms(adapter, p)
    H = np.diag(weights)
    g = H @ nominal
    Aeq = np.zeros((4, 9))
    Aeq[0:2, 0:2] = gamma * np.eye(2)
    Aeq[0:2, 2] = -E * e
    Aeq[0:2, 3:5] = np.eye(2)
    Aeq[2:4, 0:2] = -(E * B - E + gamma) * np.eye(2)
    Aeq[2:4, 2] = -E * A * e
    Aeq[2:4, 5:7] = gamma * np.eye(2)
    Aeq[2:4, 7:9] = np.eye(2)
    rhs = np.concatenate([gamma * p.cop, E * A * p.cop + E * (1 - A - B) * q.stance])
    K = np.block([[H, Aeq.T], [Aeq, np.zeros((4, 4))]])
    return np.linalg.solve(K, np.concatenate([g, rhs]))[:9]


@pytest.mark.parametrize("double_support", [0.0, 0.2])
def test_two_step_qp_equals_its_closed_form_where_no_constraint_is_active(double_support):
    """With the limits far away the two-step QP's answer is the KKT solution of the
    nine-variable problem; the cases are checked to have no constraint active."""
    adapter = StepAdapter(WIDE, OMEGA)
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(600):
        p = _problem(rng, time_min=0.01, time_max=2.0, swing=np.array([0.6, 0.0]))
        p = dataclasses.replace(
            p,
            second=_second(rng, p, duration=rng.uniform(0.5, 1.2), ahead=LEG_SPAN),
            dcm=p.stance + rng.uniform([-0.02, -0.06], [0.06, 0.02]),
            double_support=double_support,
        )
        x = _two_step_closed_form(adapter, p)
        u1, tau, u2 = x[:2], x[2], x[5:7]
        low, high = adapter.box(p.stance, p.side)
        tau_lo, tau_hi = adapter.tau_bounds(p.time_min, p.time_max)
        d2 = u2 - u1
        inside = (
            np.all(u1 > low + 1e-6)
            and np.all(u1 < high - 1e-6)
            and tau_lo * 1.001 < tau < tau_hi * 0.999
            and -LEG_SPAN + 1e-6 < d2[0] < LEG_SPAN - 1e-6
            and 1e-3 + 1e-6 < p.second.side * d2[1] < LEG_SPAN - 1e-6
            and np.hypot(*(u2 - p.stance)) < LEG_SPAN * math.cos(math.pi / SPAN_SIDES) - 1e-6
        )
        if not inside:
            continue
        d = adapter.solve(p)
        assert d.footprint_next is not None
        np.testing.assert_allclose(d.footprint, u1, atol=1e-8)
        np.testing.assert_allclose(d.tau, tau, rtol=1e-8)
        np.testing.assert_allclose(d.footprint_next, u2, atol=1e-8)
        # The decision's offsets are at the touch-downs; the QP's at the ends of the
        # double supports after them, (2) of the adapter.
        E, gamma = adapter.offset_map(double_support)
        xi1 = p.cop + d.tau * (p.dcm - p.cop)
        xi2 = d.footprint_next + d.offset_next
        np.testing.assert_allclose(d.footprint + d.offset, xi1, atol=1e-12)
        np.testing.assert_allclose(E * (xi1 - p.cop) + gamma * (p.cop - u1), x[3:5], atol=1e-8)
        np.testing.assert_allclose(E * (xi2 - u1) + gamma * (u1 - u2), x[7:9], atol=1e-7)
        weights, nominal = _two_step_cost_terms(adapter, p)
        np.testing.assert_allclose(d.cost, np.sum(weights * (x - nominal) ** 2), rtol=1e-6)
        checked += 1
    assert checked >= 50


def test_two_step_limits_never_violated_on_random_problems():
    """Both footprints inside their step boxes (u2 from u1, to the other side: never
    under or across it; no further ahead than the stride bound), the swing onto u2 no
    longer than the legs span, the times and the first swing's true speed bound; the
    touch-down condition and the predicted offset at the end of the next step hold; the
    reach ahead of the COM at the touch-down (RK4) holds where the COM is given."""
    adapter = StepAdapter(ON, OMEGA)
    rng = np.random.default_rng(12)
    solved = 0
    for _ in range(500):
        side = rng.choice([-1.0, 1.0])
        p = _problem(rng, side=side)
        angle = rng.uniform(-0.4, 0.4)
        h2 = np.array([math.cos(angle), math.sin(angle)])
        p = dataclasses.replace(
            p,
            footprint_nominal=p.stance + [0.3, side * 0.3],
            swing=p.stance + [rng.uniform(-0.3, 0.1), side * 0.3],
            dcm=p.stance + rng.uniform(-0.4, 0.4, 2),
            double_support=rng.choice([0.0, 0.2]),
        )
        p = dataclasses.replace(
            p, com=rng.choice([None, 1]) and p.dcm - rng.uniform([0.0, -0.1], [0.6, 0.1])
        )
        p = dataclasses.replace(p, second=_second(rng, p, heading=h2, ahead=rng.uniform(0.0, 0.5)))
        try:
            d = adapter.solve(p)
        except ValueError:
            continue
        if d.footprint_next is None:  # fell back to one step
            continue
        solved += 1
        tol = 1e-9
        u = d.footprint - p.stance
        assert -ON.step_length_backward - tol <= u[0] <= ON.step_length_forward + tol
        assert ON.width_min - tol <= side * u[1] <= ON.width_max + tol
        assert p.time_min - tol <= d.time_left <= p.time_max + tol
        assert np.all(np.abs(d.footprint - p.swing) <= ON.swing_speed_max * d.time_left + tol)
        q = p.second
        d2 = StepAdapter.frame(q.heading) @ (d.footprint_next - d.footprint)
        ahead = min(ON.step_length_forward, q.ahead)
        assert -ON.step_length_backward - tol <= d2[0] <= ahead + tol
        assert ON.width_min - tol <= q.side * d2[1] <= ON.width_max + tol
        assert np.hypot(*(d.footprint_next - q.stance)) <= LEG_SPAN + tol
        if p.com is not None:
            x_td = _com_at_touchdown(p.com, p.dcm, p.cop, d.time_left)
            assert d.footprint[0] - x_td[0] <= ON.reach_ahead + 1e-7
        xi1 = p.cop + d.tau * (p.dcm - p.cop)
        np.testing.assert_allclose(d.footprint + d.offset, xi1, atol=1e-12)
        A, B = adapter.second_step_map(q)
        xi2 = A * xi1 + B * d.footprint + (1 - A - B) * q.stance
        np.testing.assert_allclose(d.footprint_next + d.offset_next, xi2, atol=1e-9)
    assert solved >= 400


def test_one_step_where_the_horizon_is_one_or_there_is_no_second_step():
    """Horizon 1, or no step after the next in the plan: the one-step decision."""
    rng = np.random.default_rng(2)
    two, one = StepAdapter(ON, OMEGA), StepAdapter(dataclasses.replace(ON, horizon=1), OMEGA)
    for _ in range(20):
        p = _problem(rng)
        a = two.solve(p)
        b = one.solve(dataclasses.replace(p, second=_second(rng, p)))
        assert a.footprint_next is None and b.footprint_next is None
        np.testing.assert_allclose(a.footprint, b.footprint)
        assert a.tau == b.tau


SEVEN = np.array([(0.0, 0.0), (0.25, 0.3), (0.5, 0.0), (0.75, 0.3), (1.0, 0.0), (1.25, 0.3),
                  (1.5, 0.0)])  # fmt: skip


def test_replanned_plan_with_the_footprint_after_next():
    """Footprint k+2 goes where the two-step decision put it, the later ones shift with
    it by a share falling to zero at the last footprint (no limit active here), and the
    DCM reference is still eq. 12 over the new footprints and times."""
    plan = DcmPlan(SEVEN, 1.0, OMEGA, double_support=0.2)
    u, u2 = np.array([0.55, 0.02]), np.array([0.78, 0.33])
    new = adapted_plan(plan, 1, u, 1.7, ON, footprint_next=u2)
    np.testing.assert_allclose(new.footsteps[:2], SEVEN[:2])
    np.testing.assert_allclose(new.footsteps[2], u)
    np.testing.assert_allclose(new.footsteps[3], u2)
    delta = u2 - SEVEN[3]
    for j in (4, 5, 6):
        np.testing.assert_allclose(new.footsteps[j], SEVEN[j] + (6 - j) / 3 * delta, atol=1e-12)
    assert new.step_times.tolist() == pytest.approx([1.0, 0.7, 1.0, 1.0, 1.0, 1.0, 1.0])
    # Eq. 12 by hand over the double-support ramps and single supports (the planner's
    # recursion is checked against it without ramps above): backwards from the end.
    w, D = OMEGA, 0.2
    xi = new.footsteps[-1].copy()
    starts = [xi]
    for k in range(6, -1, -1):
        p, T = new.footsteps[k], new.step_times[k]
        xi = p + math.exp(-w * (T - (D if k else 0.0))) * (xi - p)  # single support
        if k:  # the ramp from footprint k-1 to k over D
            s = (p - new.footsteps[k - 1]) / D
            off = new.footsteps[k - 1] + s / w
            xi = off + math.exp(-w * D) * (xi - (off + s * D))
        starts.append(xi)
    np.testing.assert_allclose(new.dcm_at_step_start, np.array(starts[::-1]), atol=1e-12)


def test_shifted_footprints_after_next_stay_inside_the_step_limits():
    rng = np.random.default_rng(8)
    for _ in range(200):
        u = SEVEN[1] + [rng.uniform(-0.25, 0.5), -rng.uniform(0.15, 0.38)]
        u2 = u + [rng.uniform(-0.25, 0.3), rng.uniform(0.15, 0.38)]
        fp = shifted_footprints(SEVEN, 1, u, ON, footprint_next=u2)
        np.testing.assert_allclose(fp[2], u)
        for j in range(3, len(fp)):
            step = fp[j] - fp[j - 1]
            assert -ON.step_length_backward - 1e-12 <= step[0] <= ON.step_length_forward + 1e-12
            if j == 3:  # the step right after the adapted one: no longer than the plan's
                assert step[0] <= SEVEN[j][0] - SEVEN[j - 1][0] + 1e-12
            assert ON.width_min - 1e-12 <= abs(step[1]) <= ON.width_max + 1e-12
            assert np.hypot(*(fp[j] - fp[j - 2])) <= LEG_SPAN + 1e-12


def test_the_step_box_is_laid_out_from_where_the_stance_foot_landed():
    """A stance foot that landed 60 mm off its footprint towards the swing side (as a
    hurried swing lands short) takes the step box with it: the next footprint keeps
    ``width_min`` from the foot itself, where the plan's footprint would have let the
    soles overlap; the ankle check and the CoP the adapter holds stay on the footprint,
    as the plan's ZMP does. Without a landed position the box is the footprint's."""
    from biped_dcm.loop import build_plan, build_stepping

    sc = parse_scenario(tomllib.loads(LIP_WALK.format(kind="tracking", enabled="true")))
    plan = build_plan(sc)
    t = 1.4  # single support of step 1, on the left foot at (0.3, 0.3)
    tick = round(t / sc.sim.dt)
    dcm = plan.dcm(t) + np.array([0.0, 0.12])  # pushed towards the stance side
    footprint = np.array(plan.footsteps[1])
    landed_at = footprint + np.array([0.0, -0.06])
    width_min = sc.stepping.width_min
    decided = {}
    for name, landed in (("plan", None), ("foot", lambda side: landed_at.copy())):
        stage = build_stepping(sc, plan)
        assert stage.update(tick, t, dcm, None, landed) is not None
        problem, decision = stage.last
        decided[name] = (problem, decision)
    plan_problem, plan_decision = decided["plan"]
    foot_problem, foot_decision = decided["foot"]
    np.testing.assert_array_equal(plan_problem.stance, footprint)
    np.testing.assert_array_equal(foot_problem.stance, landed_at)
    np.testing.assert_array_equal(foot_problem.cop, plan_problem.cop)
    # The push sends the footprint in to width_min, from whichever stance it is given.
    assert plan_decision.footprint[1] == pytest.approx(footprint[1] - width_min, abs=1e-9)
    assert foot_decision.footprint[1] <= landed_at[1] - width_min + 1e-9
    # From the plan's footprint that step would come 90 mm from the foot: soles 0.12 m
    # wide overlap.
    assert landed_at[1] - plan_decision.footprint[1] < sc.model.sole_width
