"""Step adjustment on the robot: nothing moves without a push (the run is the same as
without step adjustment, under the same whole-body QP settings), the soles' clearance
is measured from MuJoCo's true state, and a push the fixed footprints cannot take is
stepped out of, physically."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from biped_dcm.loop import build_plan, make_backend, n_ticks_for, run_scenario
from biped_dcm.recording.null import NullRecorder
from biped_dcm.results import evaluate, summarize
from biped_dcm.scenario import PushSpec, parse_scenario

WALK = """
name = "robot_step"
backend = "mujoco"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0], [0.9, 0.3], [1.2, 0.0]]
step_time = 1.0
double_support = 0.2
[controller]
kind = "tracking"
[stepping]
enabled = {enabled}
{robot}"""


def _run(enabled: bool, push: PushSpec | None = None, robot: str = ""):
    text = WALK.format(enabled=str(enabled).lower(), robot=f"[robot]\n{robot}" if robot else "")
    sc = parse_scenario(tomllib.loads(text))
    if push is not None:
        sc = dataclasses.replace(sc, pushes=(push,))
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    return log, evaluate(summarize(log), log)


@pytest.fixture(scope="module")
def plain():
    return _run(False)


def test_without_a_push_nothing_moves_and_the_run_is_the_same():
    """The adapter moves nothing without a push: the run with step adjustment is, bit for
    bit, the run without it under the whole-body QP settings step adjustment defaults to
    (the CMP strategy on, the contact task at 1e4)."""
    log_off, off = _run(False, robot="cmp_strategy = true\ncontact_weight = 1e4\n")
    log_on, on = _run(True)
    assert on["robot"]["cmp_strategy"] and on["robot"]["contact_weight"] == 1e4
    assert on["metrics"]["step_adjustment_max"] == 0.0
    assert on["metrics"]["stepping_solves"] == 0
    np.testing.assert_array_equal(log_on.dcm_measured[: log_on.ticks], log_off.dcm_measured)
    assert on["steps"] == off["steps"]


def test_sole_clearance_is_the_gap_between_the_soles_side_by_side(plain):
    """Walking straight with the feet 0.3 m apart, the soles (0.12 m wide) pass each
    other 0.18 m apart: the smallest distance over the run, from MuJoCo's sole boxes."""
    _, result = plain
    assert result["metrics"]["sole_clearance_min"] == pytest.approx(0.18, abs=0.01)


def test_sole_overlap_is_the_depth_the_sole_boxes_pass_into_each_other():
    """The per-tick overlap against the sole boxes' geometry: the right sole box moved
    sideways into the left one by a known depth (both level, side by side), the series
    gives that depth, the run's clearance the same negative distance; apart, zero."""
    import mujoco

    from biped_dcm.backends.mujoco_stepping import SoleClearance
    from biped_dcm.robot.model import load_mujoco

    model, data = load_mujoco(scene=True)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_forward(model, data)
    left, right = (model.geom(f"{s}_sole_box").id for s in ("left", "right"))
    clearance = SoleClearance(model, (left, right))
    clearance.update(data)  # the keyframe's stance: apart
    assert clearance.overlap == [0.0] and clearance.minimum > 0.1
    width = 2.0 * model.geom_size[left][1]
    for depth in (0.004, 0.02):
        # level both boxes and put the right one beside the left, overlapping by depth
        data.geom_xmat[left] = data.geom_xmat[right] = np.eye(3).ravel()
        data.geom_xpos[right] = data.geom_xpos[left] - [0.0, width - depth, 0.0]
        clearance.update(data)
        assert clearance.overlap[-1] == pytest.approx(depth, abs=1e-6)
    assert clearance.minimum == pytest.approx(-0.02, abs=1e-6)
    assert clearance.series()["sole_overlap"].shape == (3,)


def test_a_recovery_with_the_soles_overlapping_is_no_recovery():
    """The results judge the overlap series as the other feet conditions: overlapping
    soles from the push on make the push not recovered, with the depth and time."""
    from biped_dcm.results import _recovery
    from biped_dcm.scenario import RecoverySpec

    n = 100
    err = np.zeros(n)
    series = {name: np.zeros(n) for name in ("stance_slip", "foot_tilt", "swing_impulse")}
    series["sole_overlap"] = np.zeros(n)
    assert _recovery(err, series, RecoverySpec(), 0.001, 10, 20, n) == (20, None)
    series["sole_overlap"][40] = 0.003
    tick, why = _recovery(err, series, RecoverySpec(), 0.001, 10, 20, n)
    assert tick is None and why.startswith("the soles overlapped 3 mm") and "0.040 s" in why
    assert _recovery(err, series, RecoverySpec(sole_overlap=0.005), 0.001, 10, 20, n)[0] == 20


OPTIONS_OFF = "[robot]\ncmp_strategy = false\ncontact_weight = 1000.0\n"


@pytest.mark.parametrize(
    ("options", "start", "force_y"),
    [
        ("double_support_min = 0.2\n" + OPTIONS_OFF, 1.7, 20.0),
        (OPTIONS_OFF, 1.7, 20.0),
        ("[robot]\ncontact_weight = 1000.0\n", 1.4, -20.0),
        ("", 1.7, 20.0),
    ],
    ids=["options_off", "double_support_min", "both_options", "defaults"],
)
def test_a_2_Ns_push_moves_no_footprint_more_than_20_mm_on_the_robot(options, start, force_y):
    """The cases that come nearest on the robot (measured over both controllers, four
    directions, 40 % and 70 % of the second step), all end-of-step: with step
    adjustment's options off (``double_support_min`` the plan's 0.2 s, no CMP strategy,
    ``contact_weight`` 1000) towards the stance side at 70 % (at most 4.6 mm over the 16);
    with ``double_support_min = 0.05`` alone the same push (4.6 mm; 97-99 mm when the
    short double support was given to every decided step, not only where it costs less);
    with the CMP strategy as well, towards the swing side at 40 % (8.5 mm); at the
    defaults (both and the contact task at 1e4) towards the stance side at 70 % (14.8 mm)."""
    text = WALK.format(enabled="true", robot="")
    text = text.replace('kind = "tracking"', 'kind = "end_of_step"')
    sc = parse_scenario(tomllib.loads(text + options))
    sc = dataclasses.replace(sc, pushes=(PushSpec(start, 0.1, (0.0, force_y)),))
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    result = evaluate(summarize(log), log)
    assert not log.fell
    assert result["pushes"][0]["recovered_at"] is not None
    assert result["metrics"]["step_adjustment_max"] <= 0.02


def test_the_cmp_strategy_catches_a_backward_push_the_ankle_and_the_step_cannot():
    """Tracking, 10 N s backward at 40 % of the second step, stepping on with its other
    options off (``double_support_min`` the plan's 0.2 s, ``contact_weight`` 1000): with
    the CoP already at the heel, the run is lost without the CMP strategy (measured
    margin 9.5 N s) and recovered physically with it (18.0 N s): the feet held, the DCM
    back."""
    from pathlib import Path

    from biped_dcm.scenario import load_scenario

    base = load_scenario(
        Path(__file__).resolve().parents[1] / "scenarios/push_forward_tracking.toml"
    )
    sc = dataclasses.replace(
        base,
        stepping=dataclasses.replace(base.stepping, enabled=True, double_support_min=0.2),
        pushes=(PushSpec(1.4, 0.1, (-100.0, 0.0)),),
    )
    results = {}
    for cmp_ in (False, True):
        robot = dataclasses.replace(sc.robot, cmp_strategy=cmp_, contact_weight=1000.0)
        run = dataclasses.replace(sc, robot=robot)
        log = run_scenario(run, NullRecorder(n_ticks_for(run), run.sim.dt))
        results[cmp_] = (log, evaluate(summarize(log), log))
    log, result = results[False]
    assert log.fell or result["pushes"][0]["recovered_at"] is None
    log, result = results[True]
    assert not log.fell
    assert result["pushes"][0]["recovered_at"] is not None, result["pushes"][0]
    assert result["robot"]["cmp_strategy"] is True


def test_a_heavier_contact_task_keeps_a_push_the_default_weight_loses():
    """Tracking, 20 N s inward at 40 % of the second step, with step adjustment and both
    options: lost at the default ``robot.contact_weight`` (measured margin 19.0 N s),
    recovered physically at 10 000 (24.0 N s, the top of the grid), which holds the
    stance soles still against the other tasks; the setting reaches the whole-body QP."""
    from pathlib import Path

    from biped_dcm.scenario import load_scenario

    settings = ["stepping.enabled=true", "stepping.double_support_min=0.05",
                "robot.cmp_strategy=true"]  # fmt: skip
    path = Path(__file__).resolve().parents[1] / "scenarios/push_forward_tracking.toml"
    outcome = {}
    for weight in (1000.0, 10000.0):
        sc = load_scenario(path, [*settings, f"robot.contact_weight={weight}"])
        sc = dataclasses.replace(sc, pushes=(PushSpec(1.4, 0.1, (0.0, -200.0)),))
        backend = make_backend(sc, build_plan(sc))
        assert backend.wbc.gains.contact_weight == weight
        log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt), backend=backend)
        outcome[weight] = (log.fell, evaluate(summarize(log), log)["pushes"][0])
    fell, push = outcome[1000.0]
    assert fell or push["recovered_at"] is None
    fell, push = outcome[10000.0]
    assert not fell and push["recovered_at"] is not None, push


def test_the_cmp_strategy_leaves_a_walk_without_pushes_on_its_plan():
    """The fast walk under end-of-step (T = 0.6 s, no pushes) with ``robot.cmp_strategy``
    stays within its scenario's 10 mm DCM bound: while no rate is wanted the momentum
    task holds dL/dt = 0 only at its lighter weight (measured 4.8 mm RMS; at the full
    CMP weight it fought the swing leg's momentum, 12.6 mm), and the run passes its
    expectations. The full weight is back the tick a rate is wanted."""
    from pathlib import Path

    from biped_dcm.robot.wbc import CMP_IDLE_WEIGHT, CMP_WEIGHT
    from biped_dcm.scenario import load_scenario

    path = Path(__file__).resolve().parents[1] / "scenarios/walk_fast_end_of_step.toml"
    sc = load_scenario(path, ["robot.cmp_strategy=true"])
    backend = make_backend(sc, build_plan(sc))
    weights = set()
    solve = backend.wbc.solve

    def watched(*args, **kwargs):
        weights.add(float(backend.wbc._constants.view.momentum_weight))
        return solve(*args, **kwargs)

    backend.wbc.solve = watched
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt), backend=backend)
    result = evaluate(summarize(log), log)
    assert not log.fell
    assert result["metrics"]["dcm_error_rms"] < 0.010, result["metrics"]["dcm_error_rms"]
    assert result["passed"], result.get("checks")
    assert CMP_IDLE_WEIGHT in weights and weights <= {CMP_IDLE_WEIGHT, CMP_WEIGHT}


@pytest.mark.parametrize(
    ("name", "saturated_share"),
    [("walk_fast_tracking", 0.25), ("walk_section4_end_of_step_heavy_sensing", 0.0)],
)
def test_with_step_adjustment_on_an_unpushed_walk_asks_for_no_momentum_and_moves_nothing(
    name, saturated_share
):
    """Unpushed walks with step adjustment on, so the CMP strategy on: the fast walk under
    tracking (T = 0.6 s), whose controller wants ZMPs outside the soles on a third of the
    ticks, and the section-4 walk under end-of-step with three times the sensor noise.
    Their DCM stays on the plan, so the strategy asks for no angular momentum
    (``CMP_DCM_GATE``), nothing is decided and no footprint moves (the fast walk without
    the gate: 45 decisions, a footprint moved 18.7 mm, 7.5 mm RMS DCM error, 5.8 with
    it; with a 15 mm gate the strategy acted on 6 and 44 of their ticks)."""
    from pathlib import Path

    from biped_dcm.robot.wbc import CMP_WEIGHT
    from biped_dcm.scenario import load_scenario

    path = Path(__file__).resolve().parents[1] / f"scenarios/{name}.toml"
    sc = load_scenario(path, ["stepping.enabled=true"])
    backend = make_backend(sc, build_plan(sc))
    assert backend.wbc.gains.momentum_weight == CMP_WEIGHT  # the strategy is on
    asked = []
    want = backend.wbc.want_cmp

    def watched(offset):
        asked.append(offset is not None)
        return want(offset)

    backend.wbc.want_cmp = watched
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt), backend=backend)
    result = evaluate(summarize(log), log)
    assert result["passed"], result.get("checks")
    assert int(log.saturated[: log.ticks].sum()) >= saturated_share * log.ticks
    assert asked and not any(asked)
    assert result["metrics"]["stepping_solves"] == 0
    assert result["metrics"]["step_adjustment_max"] == 0.0
