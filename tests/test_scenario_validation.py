"""Scenario validation at its bounds: every value that used to crash or run away is
rejected before anything runs, with one line naming the file, the key and the value."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from biped_dcm.cli import main
from biped_dcm.errors import ScenarioError
from biped_dcm.loop import check_for_backend, n_ticks_for
from biped_dcm.scenario import MAX_TICKS, find_scenarios, load_scenario, safe_name, show

BASE = """
[plan]
footsteps = [[0.0, 0.0], [0.25, 0.3]]
"""
ROBOT = """
backend = "mujoco"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0]]
step_time = 1.0
double_support = 0.2
"""


def _with(base: str, table: str, line: str) -> str:
    """``base`` with ``line`` added to ``[table]`` (created at the end if missing)."""
    if not table:
        return line + "\n" + base
    head = f"[{table}]\n"
    if head in base:
        return base.replace(head, head + line + "\n")
    return base + "\n" + head + line + "\n"


PUSH = "\n[[push]]\nstart = {start}\nduration = {duration}\nforce = [10.0, 0.0]\n"

# (scenario text, key the message must name)
BAD = [
    (BASE.replace("[0.25, 0.3]]", "[1e308, 0.3]]"), "plan.footsteps[1][0]"),
    (_with(BASE, "model", "sole_width = 1e308"), "model.sole_width"),
    (_with(BASE, "model", "sole_length = 1e-300"), "model.sole_length"),
    (_with(BASE, "model", "omega = 1e-200"), "model.omega"),
    (_with(BASE, "model", "omega = 1e-160") + PUSH.format(start=0.5, duration=0.1), "model.omega"),
    (_with(BASE, "controller", "min_horizon = 1e-17"), "controller.min_horizon"),
    (_with(BASE, "controller", "min_horizon = 1e308"), "controller.min_horizon"),
    (_with(BASE, "sim", "settle = 1e308"), "sim.settle"),
    (_with(BASE, "sim", "settle = 1e12"), "sim.settle"),
    (_with(BASE, "sim", "dt = 1e-9"), "sim.dt"),
    (BASE + PUSH.format(start=1e308, duration=0.1), "push[0].start"),
    (BASE + PUSH.format(start=0.5, duration=1e308), "push[0].duration"),
    (_with(BASE, "model", "mass = " + "9" * 400), "model.mass"),
    (_with(BASE, "", "name = '" + "x" * 300 + "'"), "name"),
    (_with(BASE, "", 'name = "a\\u0000b"'), "name"),
    (_with(BASE, "", 'name = "../../x"'), "name"),
    (_with(BASE, "", 'name = "/abs/p"'), "name"),
    (_with(BASE, "", 'name = ""'), "name"),
    (_with(BASE, "", "z = " + "[" * 1000 + "]" * 1000), "(toml)"),
    (_with(BASE, "", "z = " + "{a = " * 1000 + "1" + "}" * 1000), "(toml)"),
    (_with(BASE, "controller", "b = 1.0000000000000002"), "controller.b"),
    (_with(BASE, "controller", "zmp_margin = 0.5"), "controller.zmp_margin"),
    (_with(BASE, "sim", "fall_dcm_error = 1e308"), "sim.fall_dcm_error"),
    (BASE.replace("[0.25, 0.3]]", "[0.25, 0.3]" + ", [0.0, 0.0]" * 1000 + "]"), "plan.footsteps"),
    (BASE + PUSH.format(start=0.5, duration=0.1) * 101, "push"),
    (
        _with(
            BASE.replace("footsteps", "step_time = 10.0\nfootsteps"),
            "sim",
            "dt = 0.0001\nsettle = 20.0",
        ),
        "sim.dt",
    ),
    # The robot: what its legs reach, what a swing needs, where the weight shift can go.
    (ROBOT.replace("[0.3, 0.3], [0.6, 0.0]", "[100.0, 0.3]"), "plan.footsteps[1]"),
    (ROBOT.replace("com_height = 0.57", "com_height = 100.0"), "model.com_height"),
    (ROBOT.replace("com_height = 0.57", "com_height = 1e-10"), "model.com_height"),
    (ROBOT.replace("com_height = 0.57", "omega = 1.0"), "model.omega"),
    (ROBOT.replace("step_time = 1.0", "step_time = 0.001"), "plan.step_time"),
    (ROBOT.replace("double_support = 0.2", "double_support = 0.9"), "plan.double_support"),
    (_with(ROBOT, "robot", "stance_width = 1.0"), "robot.stance_width"),
    (
        _with(
            ROBOT.replace("com_height = 0.57", "com_height = 0.5"), "robot", "stance_width = 0.4"
        ),
        "robot.stance_width",
    ),
    (_with(ROBOT, "robot", "weight_shift = 1e-300"), "robot.weight_shift"),
    (_with(ROBOT, "controller", "zmp_margin = 0.06"), "controller.zmp_margin"),
    # Step adjustment: bounded like every key.
    (_with(BASE, "stepping", "enabled = 1"), "stepping.enabled"),
    (_with(BASE, "stepping", "step_length_forward = 0.0"), "stepping.step_length_forward"),
    (_with(BASE, "stepping", "width_max = 1e308"), "stepping.width_max"),
    (_with(BASE, "stepping", "width_min = 0.38\nwidth_max = 0.2"), "stepping.width_max"),
    (_with(BASE, "stepping", "width_min = 0.5"), "stepping.width_min"),
    (_with(BASE, "stepping", "period = 0.0015"), "stepping.period"),
    (_with(BASE, "stepping", "period = 1e-9"), "stepping.period"),
    (_with(BASE, "stepping", "weight_offset = 1e-300"), "stepping.weight_offset"),
    (_with(BASE, "stepping", "weight_offset_next = 0.0"), "stepping.weight_offset_next"),
    (_with(BASE, "stepping", "weight_step_next = -1.0"), "stepping.weight_step_next"),
    (_with(BASE, "stepping", "horizon = 3"), "stepping.horizon"),
    (_with(BASE, "stepping", "horizon = 2.0"), "stepping.horizon"),
    (_with(BASE, "stepping", "horizon = true"), "stepping.horizon"),
    (_with(BASE, "stepping", 'horizon = "two"'), "stepping.horizon"),
    (_with(BASE, "stepping", "ankle_share = 2.0"), "stepping.ankle_share"),
    (_with(BASE, "stepping", "swing_speed_max = -1.0"), "stepping.swing_speed_max"),
    (_with(BASE, "stepping", "double_support_min = -0.1"), "stepping.double_support_min"),
    (_with(BASE, "stepping", 'double_support_min = "short"'), "stepping.double_support_min"),
    (_with(BASE, "stepping", "double_support_min = nan"), "stepping.double_support_min"),
    (_with(BASE, "stepping", "gait = 1.0"), "stepping.gait"),
    (_with(ROBOT, "robot", 'joint_level = "velocity"'), "robot.joint_level"),
    (_with(ROBOT, "robot", "joint_level = 1"), "robot.joint_level"),
    (_with(ROBOT, "robot", 'joint_level = "position"\nkp = 300.0'), "robot.kp"),
    (_with(ROBOT, "robot", "cmp_strategy = 1"), "robot.cmp_strategy"),
    (_with(ROBOT, "robot", 'joint_level = "position"\ncmp_strategy = true'), "robot.cmp_strategy"),
    (_with(ROBOT, "robot", 'joint_level = "position"\nkd = 30.0'), "robot.kd"),
    (_with(ROBOT, "robot", "contact_weight = 0.5"), "robot.contact_weight"),
    (_with(ROBOT, "robot", "contact_weight = 1e7"), "robot.contact_weight"),
    (_with(ROBOT, "robot", 'contact_weight = "high"'), "robot.contact_weight"),
    (
        _with(ROBOT, "robot", 'joint_level = "position"\ncontact_weight = 1e4'),
        "robot.contact_weight",
    ),
]


@pytest.mark.parametrize(("text", "key"), BAD)
def test_out_of_bounds_value_exits_2_naming_the_key(tmp_path, capsys, text, key):
    """An out-of-bounds value: exit 2 before anything is written, one line naming the file
    and the key the file wrote (and the value, where there is one)."""
    path = tmp_path / "s.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"biped-dcm: error: {path}: {key}: "), err
    assert not out.exists()


def test_values_in_bounds_still_load_and_give_finite_numbers():
    """The bounds keep the values the scenarios here use, and the extremes they allow make
    finite plans (a bound that let an overflow through would fail here)."""
    for p in find_scenarios([Path(__file__).resolve().parents[1] / "scenarios"]):
        check_for_backend(load_scenario(p))
    text = _with(BASE.replace("footsteps", "step_time = 10.0\nfootsteps"), "model", "omega = 31.3")
    sc = _load(text)
    assert sc.model.omega * sc.plan.step_time < 700  # e^(wT) finite
    assert n_ticks_for(sc) <= MAX_TICKS + 1


def _load(text: str, name: str = "s.toml"):
    import tomllib

    from biped_dcm.scenario import parse_scenario

    return parse_scenario(tomllib.loads(text), name)


def test_the_tick_bound_names_the_key_the_file_wrote():
    """A run too long for the tick bound names sim.settle / sim.dt if the file set them,
    else the footprints (never a key the file did not write)."""
    many = "[" + ", ".join(f"[{0.1 * i:.1f}, 0.0]" for i in range(30)) + "]"
    text = f"[plan]\nfootsteps = {many}\nstep_time = 10.0\n"  # 300 s: 300,001 ticks
    with pytest.raises(ScenarioError) as e:
        _load(text)
    assert e.value.key == "plan.footsteps" and "ticks" in e.value.problem
    with pytest.raises(ScenarioError) as e:
        _load(text + "[sim]\nsettle = 0.5\n")
    assert e.value.key == "sim.settle" and "ticks" in e.value.problem
    with pytest.raises(ScenarioError) as e:
        _load(text + "[sim]\ndt = 0.002\nsettle = 400.0\n")
    assert e.value.key == "sim.settle" and "<= 60" in e.value.problem
    assert n_ticks_for(_load(text.replace("10.0", "9.9"))) <= MAX_TICKS + 1


def test_default_name_from_an_odd_file_stem_is_a_plain_file_name(tmp_path):
    """Without ``name``, the file stem is made a plain file name, so outputs stay in --out."""
    odd = tmp_path / "we ird;$(x).toml"
    odd.write_text(BASE + "\n[sim]\nsettle = 0.0\n")
    out = tmp_path / "out"
    assert main(["run", str(odd), "--out", str(out), "--quiet", "--no-rrd"]) == 0
    (written,) = list(out.iterdir())
    assert written.name == "we_ird___x_.json"
    assert safe_name("..") == "scenario" and safe_name("../../etc") == "etc"


def test_unicode_names_are_allowed(tmp_path):
    """A name in letters of any script is a plain file name and is kept."""
    assert _load(_with(BASE, "", 'name = "schritt_über"')).name == "schritt_über"


def test_messages_render_huge_and_nested_values_briefly():
    """Error messages show a 400-digit integer or a deep list in a few words, on one line."""
    assert show(10**400) == "an integer of 401 digits"
    assert len(show([[[[[[1.0] * 50]]]]])) <= 60
    assert "\n" not in show("a\nb")


def test_results_json_is_strict(tmp_path):
    """The results JSON has no NaN or Infinity: non-finite numbers are written as null."""
    from biped_dcm.results import results_json

    text = results_json({"a": float("inf"), "b": [float("nan"), 1.0], "c": {"d": -float("inf")}})
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == {
        "a": None,
        "b": [None, 1.0],
        "c": {"d": None},
    }


def test_the_robots_step_adjustment_defaults_follow_stepping_enabled(tmp_path):
    """Left out, ``robot.cmp_strategy`` and ``robot.contact_weight`` follow ``[stepping]
    enabled`` at the torque joint level (on and 1e4 with it, off and 1000 without); at the
    position joint level they stay off; a value the file gives is kept; a scenario whose
    step adjustment is turned on in code (``dataclasses.replace``) gets them with it."""
    import dataclasses

    def robot(text: str):
        path = tmp_path / "r.toml"
        path.write_text(text)
        return load_scenario(path)

    plain = robot(ROBOT)
    assert plain.robot.cmp_strategy is None and plain.robot.contact_weight is None
    r = plain.robot_resolved
    assert (r.cmp_strategy, r.contact_weight) == (False, 1000.0)
    stepping = robot(_with(ROBOT, "stepping", "enabled = true"))
    r = stepping.robot_resolved
    assert (r.cmp_strategy, r.contact_weight) == (True, 1e4)
    assert stepping.resolved()["robot"]["cmp_strategy"] is True
    assert stepping.stepping.double_support_min == 0.05
    turned = dataclasses.replace(plain, stepping=stepping.stepping)
    assert turned.robot_resolved == r
    given = _with(_with(ROBOT, "stepping", "enabled = true"), "robot", "cmp_strategy = false")
    r = robot(_with(given, "robot", "contact_weight = 2000.0")).robot_resolved
    assert (r.cmp_strategy, r.contact_weight) == (False, 2000.0)
    servo = _with(_with(ROBOT, "stepping", "enabled = true"), "robot", 'joint_level = "position"')
    r = robot(servo).robot_resolved
    assert (r.cmp_strategy, r.contact_weight) == (False, 1000.0)
