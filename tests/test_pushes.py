"""Pushes act on whole ticks: the impulse delivered is force x duration, decided once."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from biped_dcm.loop import n_ticks_for, run_scenario
from biped_dcm.pushes import PushSchedule, TickPush, nearest_tick
from biped_dcm.recording import NullRecorder
from biped_dcm.results import summarize
from biped_dcm.scenario import PushSpec, parse_scenario

DT = 0.001  # [s]

LIP_WALK = """
name = "lip_push"
backend = "lip"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0], [0.9, 0.3]]
step_time = 1.0
[controller]
kind = "tracking"
[sim]
settle = 0.2
[[push]]
start = {start}
duration = {duration}
force = [{fx}, {fy}]
"""


def _ticks(schedule: PushSchedule, lo: int, hi: int) -> np.ndarray:
    """Force ``(hi - lo, 2)`` [N] on ticks ``[lo, hi)``."""
    return np.array([schedule.force(k) for k in range(lo, hi)])


@pytest.mark.parametrize("duration_ms", [1, 7, 50, 100, 250])
def test_a_push_on_the_grid_delivers_force_times_duration_at_every_start(duration_ms):
    """For every start on the 1 ms grid from 0 to 3 s (1.85 s among them) the schedule
    applies the force on exactly duration / dt ticks, from the start's tick on (and on
    none of the 20 ticks either side), so the impulse summed over the ticks is
    force x duration (to rounding of the sum)."""
    force = (40.0, -20.0)
    for start_ms in range(0, 3001):
        start, duration = start_ms / 1000, duration_ms / 1000
        schedule = PushSchedule((PushSpec(start, duration, force),), DT)
        lo = max(start_ms - 20, 0)
        f = _ticks(schedule, lo, start_ms + duration_ms + 20)
        active = (lo + np.nonzero(f[:, 0])[0]).tolist()
        assert active == list(range(start_ms, start_ms + duration_ms)), start
        np.testing.assert_allclose(
            f.sum(axis=0) * DT, np.array(force) * duration, rtol=1e-12, err_msg=str(start)
        )
        assert schedule.delivered(0) == pytest.approx((force[0] * duration, force[1] * duration))


def test_float_time_windows_catch_one_tick_too_many_at_1_85_s():
    """The defect the tick rule removes: comparing float times, a 0.1 s push from 1.85 s
    acts on 101 ticks (4.04 N s at 40 N); the schedule's window has 100."""
    start, duration = 1.85, 0.1
    float_rule = sum(1 for k in range(3000) if start <= k * DT < start + duration)
    assert float_rule == 101
    schedule = PushSchedule((PushSpec(start, duration, (40.0, 0.0)),), DT)
    first, stop = schedule.window(0)
    assert (first, stop - first) == (1850, 100)


def test_off_grid_starts_and_durations_round_to_the_nearest_tick():
    """Off the grid: start and duration go to the nearest tick (halves up), and a push
    shorter than half a tick still acts for one; ``delivered`` says what it gave."""
    assert nearest_tick(0.00049, DT) == 0 and nearest_tick(0.0005, DT) == 1
    s = PushSchedule((PushSpec(0.0104, 0.0026, (10.0, 0.0)),), DT)
    assert s.window(0) == (10, 13)
    assert s.delivered(0) == pytest.approx((10.0 * 0.003, 0.0))
    s = PushSchedule((PushSpec(0.002, 0.0001, (10.0, 0.0)),), DT)
    assert s.window(0) == (2, 3)
    assert s.delivered(0) == pytest.approx((10.0 * DT, 0.0))
    assert s.delivered(0, ticks_run=2) == (0.0, 0.0)  # the run ended before it


def test_overlapping_pushes_add_and_each_is_listed_with_its_body():
    """Two pushes overlapping: the tick's force is their sum, and ``active`` lists both
    (in scenario order) so the robot applies each at its own body and point."""
    a = PushSpec(0.010, 0.005, (1.0, 2.0))
    b = PushSpec(0.012, 0.005, (10.0, 0.0), body="pelvis", point=(0.0, 0.1, 0.0))
    s = PushSchedule((a, b), DT)
    assert s.at(9).active == () and not np.any(s.at(9).force)
    assert s.at(11).active == (a,)
    both = s.at(13)
    assert both.active == (a, b)
    np.testing.assert_array_equal(both.force, [11.0, 2.0])
    assert s.at(16).active == (b,) and s.at(17).active == ()


@pytest.mark.parametrize("start", [0.4, 1.55, 1.85, 2.05])
def test_the_loop_and_the_point_mass_deliver_the_scheduled_impulse(start):
    """End to end on the LIP: the pushes the loop logged per tick sum to force x duration
    and the results report that impulse, on 100 ticks from the start's."""
    fx, fy, duration = 40.0, 10.0, 0.1
    text = LIP_WALK.format(start=start, duration=duration, fx=fx, fy=fy)
    sc = parse_scenario(tomllib.loads(text), "<lip_push>", text)
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    result = summarize(log)
    n = log.ticks
    np.testing.assert_allclose(log.push_force[:n].sum(axis=0) * log.dt, [4.0, 1.0], rtol=1e-12)
    (p,) = result["pushes"]
    np.testing.assert_allclose(p["impulse"], [4.0, 1.0], rtol=1e-12)
    assert p["applied_ticks"] == 100 and p["applied_start"] == pytest.approx(start)


def test_the_lip_backend_applies_exactly_what_it_is_handed():
    """The backend takes the tick's force from the loop's schedule, never from the
    scenario: a push handed to it that the scenario does not have moves the point mass
    as eq. (16) says, and a tick with nothing handed does not."""
    from biped_dcm.backends.lip import LipBackend
    from biped_dcm.loop import build_plan

    text = LIP_WALK.format(start=0.5, duration=0.1, fx=40.0, fy=0.0)
    sc = parse_scenario(tomllib.loads(text), "<lip_push>", text)
    plan = build_plan(sc)
    quiet, pushed = LipBackend(sc, plan), LipBackend(sc, plan)
    zmp = plan.sample(0.0).zmp
    quiet.advance(zmp, PushSchedule((), DT).at(0))
    pushed.advance(zmp, TickPush(np.array([0.0, 30.0]), (PushSpec(0.0, DT, (0.0, 30.0)),)))
    dv = (pushed.com_vel - quiet.com_vel) * sc.model.mass
    np.testing.assert_allclose(dv, [0.0, 30.0 * DT], rtol=1e-3)


def test_at_answers_every_tick_by_the_windows_in_any_order():
    """PushSchedule.at, which keeps its last answer for the ticks it holds for, gives on
    every tick (asked in order, backwards and at random) exactly the pushes whose windows
    [first, first + count) hold that tick, overlapping or not."""
    rng = np.random.default_rng(3)
    specs = tuple(
        PushSpec(start=float(s), duration=float(d), force=(float(f), 1.0))
        for s, d, f in zip(rng.uniform(0.0, 0.5, 6), rng.uniform(0.001, 0.1, 6),
                           rng.uniform(-30, 30, 6), strict=True)
    )  # fmt: skip
    schedule = PushSchedule(specs, 0.001)
    ticks = np.arange(0, 700)
    for order in (ticks, ticks[::-1], rng.permutation(ticks)):
        for tick in order.tolist():
            acting = tuple(
                p for i, p in enumerate(specs)
                if schedule.first[i] <= tick < schedule.first[i] + schedule.count[i]
            )  # fmt: skip
            got = schedule.at(tick)
            assert got.active == acting
            assert np.array_equal(got.force, sum((np.array(p.force) for p in acting), np.zeros(2)))
