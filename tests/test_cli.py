"""The command line as a user runs it: plan, run, check, exit codes, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from biped_dcm.cli import main
from biped_dcm.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

GOOD = """
name = "t"
backend = "lip"
[model]
omega = 4.427
[plan]
footsteps = [[0.0, 0.0], [0.25, 0.3], [0.5, 0.0]]
step_time = 1.0
[controller]
kind = "tracking"
[sim]
settle = 0.2
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "key", "words"),
    [
        ("bogus = 1\n" + GOOD, "bogus", "unknown key"),
        (GOOD.replace("step_time = 1.0", "step_time = 'one'"), "plan.step_time", "number"),
        (GOOD.replace("step_time = 1.0", "step_time = -1.0"), "plan.step_time", ">= 0.01"),
        (
            GOOD + "\n[[push]]\nstart = -0.5\nduration = 0.1\nforce = [1.0, 0.0]\n",
            "push[0].start",
            ">= 0",
        ),
        (
            GOOD.replace("[[0.0, 0.0], [0.25, 0.3], [0.5, 0.0]]", "[[0.0, 0.0]]"),
            "plan.footsteps",
            "at least two",
        ),
        (
            GOOD.replace('kind = "tracking"', 'kind = "pid"'),
            "controller.kind",
            "open_loop, end_of_step, tracking",
        ),
        (GOOD.replace('backend = "lip"', 'backend = "gazebo"'), "backend", "lip, mujoco"),
        (GOOD.replace("[plan]", "[plan]\nwhat = 3"), "plan.what", "unknown key"),
        (
            GOOD.replace("[[0.0, 0.0], [0.25, 0.3]", "[[0.0, 0.0], [0.25]"),
            "plan.footsteps[1]",
            "2 numbers",
        ),
        (GOOD + "\n[expect]\noutcome = 'win'\n", "expect.outcome", "recover, fall"),
        (GOOD.replace("[sim]", "[sim]\nsettle = true\n[x]"), "sim.settle", "number"),
    ],
)
def test_bad_scenario_exits_2_naming_file_and_key(tmp_path, capsys, text, key, words):
    """Each kind of bad input: exit 2, one line naming the file, the key path, what is allowed."""
    path = _write(tmp_path, text)
    for argv in (["plan", str(path)], ["run", str(path), "--no-rrd", "--json", "-"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert str(path) in err and f": {key}:" in err and words in err, err


def test_toml_syntax_error_exits_2(tmp_path, capsys):
    """A TOML syntax error names the file and the line, exit 2."""
    path = _write(tmp_path, GOOD + "\n[plan\n")
    assert main(["run", str(path), "--no-rrd"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "TOML syntax error" in err and "line" in err


def test_unreadable_file_exits_2(tmp_path, capsys):
    """A missing or unreadable file exits 2 with its name."""
    missing = tmp_path / "nope.toml"
    assert main(["plan", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
    assert main(["check", str(missing)]) == 2


def test_unknown_controller_override_exits_2(tmp_path, capsys):
    """``--controller`` with an unknown name exits 2 and lists the allowed ones."""
    path = _write(tmp_path, GOOD)
    assert main(["run", str(path), "--no-rrd", "--controller", "pid"]) == 2
    err = capsys.readouterr().err
    assert "--controller" in err and "end_of_step" in err


def test_no_traceback_from_console_script(tmp_path):
    """The installed console script prints no traceback on bad input."""
    path = _write(tmp_path, GOOD.replace("step_time = 1.0", "step_time = 0"))
    proc = subprocess.run(
        [sys.executable, "-m", "biped_dcm.cli", "run", str(path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ},
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "plan.step_time" in proc.stderr


def _closed_pipe_run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """The console script with its standard output a pipe nobody reads any more (the
    read end closed before it starts: every write fails, as after ``| head`` is done)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        return subprocess.run(
            [sys.executable, "-m", "biped_dcm.cli", *args],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
        )
    finally:
        os.close(write_end)


@pytest.mark.parametrize("json_flag", [["--json"], []])
def test_plan_into_a_closed_pipe_ends_quietly(tmp_path, json_flag):
    """``plan ... | head -c 0``: no "internal error", exit 141 (128 + SIGPIPE)."""
    path = _write(tmp_path, GOOD)
    proc = _closed_pipe_run(["plan", str(path), *json_flag], tmp_path)
    assert proc.returncode == 141, proc.stderr
    assert proc.stderr == ""


def test_run_into_a_closed_pipe_keeps_its_results(tmp_path):
    """A run whose summary cannot be printed still leaves its results and recording."""
    path = _write(tmp_path, GOOD)
    proc = _closed_pipe_run(["run", str(path), "--out", "o", "--no-rrd"], tmp_path)
    assert proc.returncode == 141, proc.stderr
    assert "internal error" not in proc.stderr
    assert json.loads((tmp_path / "o" / "t.json").read_text())["passed"] is True


def test_plan_json_contract(capsys):
    """``plan --json`` has the documented fields and the recursion's end condition."""
    assert main(["plan", str(SCENARIOS / "paper_fig5_open_loop.toml"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["omega"] == pytest.approx(4.427)
    assert len(d["steps"]) == 6
    for s in d["steps"]:
        assert set(s) >= {"index", "t_start", "zmp", "dcm_start", "com_start"}
    assert d["steps"][0]["com_start"] == [0.0, 0.0]
    assert d["dcm_end"] == [1.25, 0.3]


def test_run_json_contract_and_exit_codes(tmp_path, capsys):
    """``run`` writes JSON with the contract's fields; exit 0 when expectations hold, 1 when not."""
    ok = _write(tmp_path, GOOD + "\n[expect]\noutcome = 'recover'\n", "ok.toml")
    out = tmp_path / "r.json"
    assert main(["run", str(ok), "--no-rrd", "--json", str(out), "--quiet"]) == 0
    r = json.loads(out.read_text())
    for key in (
        "scenario",
        "backend",
        "controller",
        "omega",
        "passed",
        "fell",
        "fall_time",
        "sim_time",
        "wall_time",
        "realtime_factor",
        "steps",
        "metrics",
    ):
        assert key in r
    assert r["controller"]["kind"] == "tracking" and r["controller"]["b"] == 1.1
    assert r["controller"]["dT"] == pytest.approx(0.0953102 / 4.427, rel=1e-5)
    for s in r["steps"]:
        assert set(s) >= {
            "index",
            "t_start",
            "t_end",
            "zmp_planned",
            "dcm_end_planned",
            "dcm_end_measured",
        }
    assert set(r["metrics"]) >= {"dcm_error_max", "dcm_error_final", "zmp_saturated_ticks"}
    bad = _write(tmp_path, GOOD + "\n[expect]\noutcome = 'fall'\n", "bad.toml")
    assert main(["run", str(bad), "--no-rrd", "--json", str(out), "--quiet"]) == 1
    assert json.loads(out.read_text())["passed"] is False


def test_check_table_and_junit(tmp_path, capsys):
    """``check`` runs a folder, prints a table, writes JUnit XML, and fails if any fails."""
    d = tmp_path / "suite"
    d.mkdir()
    _write(d, GOOD + "\n[expect]\noutcome = 'recover'\n", "a.toml")
    _write(d, GOOD + "\n[expect]\noutcome = 'fall'\n", "b.toml")
    junit = tmp_path / "j.xml"
    assert main(["check", str(d), "--junit", str(junit), "--jobs", "1"]) == 1
    out = capsys.readouterr().out
    assert "PASS" in out and "FAIL" in out and "1/2 scenarios passed" in out
    import xml.etree.ElementTree as ET

    suite = ET.parse(junit).getroot()
    assert suite.get("tests") == "2" and suite.get("failures") == "1"
    (d / "b.toml").unlink()
    assert main(["check", str(d), "--jobs", "1"]) == 0


def test_unknown_push_body_on_the_robot_exits_2(tmp_path, capsys):
    """A push on a body the robot does not have: exit 2 naming the key and the bodies."""
    text = (
        GOOD.replace('backend = "lip"', 'backend = "mujoco"').replace(
            "omega = 4.427", "com_height = 0.57"
        )
        + '\n[[push]]\nstart = 0.5\nduration = 0.1\nforce = [10.0, 0.0]\nbody = "nose"\n'
    )
    path = _write(tmp_path, text)
    assert main(["run", str(path), "--no-rrd", "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "push[0].body" in err and "'nose'" in err and "pelvis" in err
    # Caught before anything is written: no empty recording is left behind.
    rrd = tmp_path / "bad.rrd"
    assert main(["run", str(path), "--rrd", str(rrd)]) == 2
    assert not rrd.exists()


def test_first_robot_run_says_it_compiles_the_kernels(tmp_path, capsys, monkeypatch):
    """With the kernel cache empty, a robot run first says that it compiles (~30 s); with
    it filled (as after any robot run), nothing is said."""
    import biped_dcm.robot.jit as jit
    from biped_dcm.backends.mujoco_kernels import load_kernels

    load_kernels()
    assert jit.kernels_cached()  # compiled or loaded: the cache beside the package is there
    text = GOOD.replace('backend = "lip"', 'backend = "mujoco"').replace(
        "omega = 4.427", "com_height = 0.57"
    )
    path = _write(tmp_path, text)
    args = ["run", str(path), "--no-rrd", "--json", str(tmp_path / "r.json")]
    main(args)
    assert "compiling" not in capsys.readouterr().err
    monkeypatch.setattr(jit, "kernels_cached", lambda: False)
    main(args)
    assert "compiling the robot loop's numba kernels" in capsys.readouterr().err


def test_set_changes_scenario_keys_and_the_results_say_so(tmp_path, capsys):
    """``--set TABLE.KEY=VALUE`` (repeatable) sets keys over the file, a missing table
    included; the run is the one the changed file would give (the same results as a
    file with those keys written in it), and the results JSON lists the settings."""
    path = _write(tmp_path, GOOD)
    out_set, out_file = tmp_path / "set.json", tmp_path / "file.json"
    settings = ["--set", 'controller.kind="end_of_step"', "--set", "stepping.enabled=true"]
    assert main(["run", str(path), "--no-rrd", "--json", str(out_set), "--quiet", *settings]) == 0
    edited = (
        GOOD.replace('kind = "tracking"', 'kind = "end_of_step"') + "[stepping]\nenabled = true\n"
    )
    path2 = _write(tmp_path, edited, "edited.toml")
    assert main(["run", str(path2), "--no-rrd", "--json", str(out_file), "--quiet"]) == 0
    with_set, with_file = json.loads(out_set.read_text()), json.loads(out_file.read_text())
    assert with_set["overrides"] == ['controller.kind="end_of_step"', "stepping.enabled=true"]
    assert with_file["overrides"] == []
    assert with_set["controller"]["kind"] == "end_of_step" and with_set["stepping"]["enabled"]
    assert with_set["steps"] == with_file["steps"]
    assert with_set["metrics"]["dcm_error_max"] == with_file["metrics"]["dcm_error_max"]
    assert main(["plan", str(path), "--json", "--set", "plan.step_time=0.8"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert [s["t_start"] for s in plan["steps"]] == pytest.approx([0.0, 0.8, 1.6])


@pytest.mark.parametrize(
    ("setting", "words"),
    [
        ("stepping.width_max=-1", ["stepping.width_max (from --set)", "-1", "s.toml"]),
        ("stepping.enabled=yes", ["stepping.enabled", "'yes' is not a TOML value"]),
        ("stepping.bogus=1", ["stepping.bogus (from --set)", "unknown key"]),
        ("nosuch.key=1", ["nosuch (from --set)", "unknown key"]),
        ("enabled", ["'enabled'", "TABLE.KEY=VALUE"]),
        ("plan.step_time.x=1", ["'plan.step_time' is not a table"]),
        ("push.start=1", ["'push' is not a table"]),
    ],
)
def test_a_bad_set_exits_2_naming_the_key_and_the_value(tmp_path, capsys, setting, words):
    """A malformed ``--set``, or a value the scenario rejects, exits 2 before any file is
    written, naming the key and the value."""
    path = _write(tmp_path, GOOD + "\n[[push]]\nstart = 1.2\nduration = 0.1\nforce = [10.0, 0.0]\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--set", setting]) == 2
    err = capsys.readouterr().err
    for word in words:
        assert word in err, (setting, err)
    assert not out.exists()


ROBOT = GOOD.replace('backend = "lip"', 'backend = "mujoco"').replace(
    "omega = 4.427", "com_height = 0.57"
)


def test_a_setting_of_the_robots_tables_is_left_out_of_point_mass_scenarios(tmp_path):
    """``where_applicable`` (``check --set``): a [robot] or [sensing] setting is set on a
    robot scenario, left out of a point-mass one (which may not have those tables), and
    ``Scenario.overrides`` lists what was applied; a --set of the backend counts."""
    from biped_dcm.scenario import load_scenario

    settings = ["robot.kp=150.0", "sensing.seed=7", "stepping.enabled=true"]
    robot = load_scenario(_write(tmp_path, ROBOT, "r.toml"), settings, where_applicable=True)
    lip = load_scenario(_write(tmp_path, GOOD, "l.toml"), settings, where_applicable=True)
    assert robot.robot.kp == 150.0 and robot.sensing.seed == 7 and robot.stepping.enabled
    assert robot.overrides == tuple(settings)
    assert lip.stepping.enabled and lip.overrides == ("stepping.enabled=true",)
    lip_h = _write(tmp_path, GOOD.replace("omega = 4.427", "com_height = 0.57"), "h.toml")
    moved = load_scenario(lip_h, ['backend="mujoco"', "robot.kp=150.0"], where_applicable=True)
    assert moved.backend == "mujoco" and moved.robot.kp == 150.0
    with pytest.raises(ScenarioError, match=r"robot \(from --set\)"):
        load_scenario(tmp_path / "l.toml", ["robot.kp=150.0"])  # run/plan: still an error
    # The whole-body QP's keys only at the torque joint level.
    position = _write(tmp_path, ROBOT + '[robot]\njoint_level = "position"\n', "p.toml")
    settings = ["robot.contact_weight=1e4", "robot.cmp_strategy=true", "robot.swing_clearance=0.06"]
    servo = load_scenario(position, settings, where_applicable=True)
    assert servo.overrides == ("robot.swing_clearance=0.06",)
    assert servo.robot.contact_weight is None and servo.robot.swing_clearance == 0.06
    assert servo.robot_resolved.contact_weight == 1000.0 and not servo.robot_resolved.cmp_strategy
    torque = load_scenario(
        position, ['robot.joint_level="torque"', *settings], where_applicable=True
    )
    assert torque.robot.contact_weight == 1e4 and torque.robot.cmp_strategy
    with pytest.raises(ScenarioError, match=r"robot.contact_weight \(from --set\)"):
        load_scenario(position, settings)


def test_check_set_applies_to_every_scenario_it_can(tmp_path, capsys):
    """``check --set``: each scenario runs with the settings, its results JSON lists them,
    and the table says how many scenarios each was applied to."""
    folder = tmp_path / "s"
    folder.mkdir()
    _write(folder, GOOD, "a.toml")
    _write(folder, GOOD.replace('name = "t"', 'name = "u"'), "b.toml")
    out = tmp_path / "o"
    assert (
        main(["check", str(folder), "--jobs", "1", "--out", str(out), "--set", "controller.b=1.3"])
        == 0
    )
    text = capsys.readouterr().out
    assert "--set controller.b=1.3: applied to 2 of 2 scenarios run" in text
    for name in ("a", "b"):
        r = json.loads((out / f"{name}.json").read_text())
        assert r["overrides"] == ["controller.b=1.3"] and r["controller"]["b"] == 1.3


@pytest.mark.parametrize(
    ("setting", "words"),
    [
        ("robot.kp=150.0", ["--set robot.kp=150.0", "applies to none of the 2 scenarios"]),
        ("controller.b=-1", ["a.toml", "controller.b (from --set)", "-1"]),
        ("controller.b", ["'controller.b'", "TABLE.KEY=VALUE"]),
    ],
)
def test_a_bad_check_set_exits_2_before_anything_runs(tmp_path, capsys, setting, words):
    """A setting no scenario found can take, or one a file rejects, is bad input for the
    whole check: exit 2, one line naming it, nothing run or written."""
    folder = tmp_path / "s"
    folder.mkdir()
    _write(folder, GOOD, "a.toml")
    _write(folder, GOOD.replace('name = "t"', 'name = "u"'), "b.toml")
    out = tmp_path / "o"
    assert main(["check", str(folder), "--jobs", "1", "--out", str(out), "--set", setting]) == 2
    captured = capsys.readouterr()
    for word in words:
        assert word in captured.err, (setting, captured.err)
    assert "scenarios passed" not in captured.out
    assert not any(out.glob("*.json"))


def test_the_run_summary_names_the_steps_that_step_adjustment_changed():
    """``run``'s summary with step adjustment on: one line of decisions, then one per
    step whose footprint moved or whose duration changed (from the results' planned
    and adapted figures); nothing else listed."""
    import io

    from biped_dcm.cli_run import print_steps

    def step(i, planned, adapted, t_start, t_end, t_end_planned):
        return {"index": i, "footprint": planned, "footprint_adapted": adapted,
                "t_start": t_start, "t_end": t_end, "t_end_planned": t_end_planned}  # fmt: skip

    r = {
        "metrics": {"stepping_solves": 3, "step_adjustment_max": 0.05},
        "steps": [
            step(0, [0.0, 0.0], [0.0, 0.0], 0.0, 1.0, 1.0),
            step(1, [0.3, 0.3], [0.3, 0.3], 1.0, 1.9, 2.0),  # 100 ms shorter
            step(2, [0.6, 0.0], [0.63, 0.04], 1.9, 2.9, 3.0),  # moved 50 mm
            step(3, [0.9, 0.3], [0.9, 0.3], 2.9, 3.9, 4.0),  # shifted, not changed
        ],
    }
    out = io.StringIO()
    print_steps(r, out)
    assert out.getvalue().splitlines() == [
        "  step adjustment: 3 decisions, a footprint moved 50.00 mm at most",
        "    step 1: 100 ms shorter",
        "    step 2: footprint 50.00 mm off, at (0.630, 0.040) m",
    ]
    r["steps"] = r["steps"][:1]
    out = io.StringIO()
    print_steps(r, out)
    assert out.getvalue() == "  step adjustment: 3 decisions; nothing moved\n"
