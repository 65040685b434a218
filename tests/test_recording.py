"""Recordings read back from the .rrd file: robot geometry, body poses, plots, CLI runs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from biped_dcm.backends.lip import LipBackend
from biped_dcm.backends.mujoco_view import BodyPoseSampler, robot_geometry
from biped_dcm.cli import main
from biped_dcm.recording import (
    NullRecorder,
    Recorder,
    StandardBlueprint,
    quat_wxyz_to_xyzw,
    standard_blueprint,
)
from biped_dcm.robot.model import JOINT_NAMES, SIDES

ROOT = Path(__file__).resolve().parents[1]
FIG10 = ROOT / "scenarios" / "paper_fig10_push_tracking.toml"
FIG10_TICKS = 7001  # 6 steps of 1 s + 1 s settle at 1 kHz, both ends included


# ---------------------------------------------------------------------- helpers


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """Entity path -> its rows, each a dict of column name -> value (static rows too)."""
    store = RrdReader(path).stream().collect()
    rows: dict[str, list[dict]] = {}
    for chunk in store.stream().to_chunks():
        batch = chunk.to_record_batch()
        columns = {}
        for name, column in zip(batch.schema.names, batch.columns, strict=True):
            if pa.types.is_duration(column.type):  # as seconds, from whole nanoseconds
                column = pc.divide(column.cast(pa.int64()).cast(pa.float64()), 1e9)
            columns[name] = column.to_pylist()
        n = batch.num_rows
        rows.setdefault(chunk.entity_path, []).extend(
            {k: v[i] for k, v in columns.items()} for i in range(n)
        )
    return rows


def timed(rows: list[dict]) -> list[dict]:
    """The rows on the sim_time timeline, in time order (static style rows dropped)."""
    out = [r for r in rows if r.get("sim_time") is not None]
    return sorted(out, key=lambda r: r["sim_time"])


def static_value(rows: list[dict], column: str):
    """The value of a column in the entity's static row."""
    values = [r[column] for r in rows if r.get("sim_time") is None and r.get(column) is not None]
    assert len(values) == 1, (column, values)
    return values[0]


def seconds(row: dict) -> float:
    return row["sim_time"]


def _rotation_xyzw(q) -> np.ndarray:
    return Rotation.from_quat(np.asarray(q, dtype=float)).as_matrix()  # scipy: x y z w


# ---------------------------------------------------------------------- geometry


def test_robot_geometry_has_every_visual_geom_soles_and_floor(mj_scene):
    """Every group-2 geom, both sole boxes and the floor plane are drawn, uniquely named."""
    specs = robot_geometry(mj_scene)
    visual = [g for g in range(mj_scene.ngeom) if mj_scene.geom_group[g] == 2]
    assert len([s for s in specs if not s.collision]) == len(visual)
    names = {(s.body, s.name) for s in specs}
    assert len(names) == len(specs)
    assert {("left_foot", "left_sole_box"), ("right_foot", "right_sole_box")} <= names
    floor = [s for s in specs if s.type == "plane"]
    assert [(s.body, s.name) for s in floor] == [("world", "floor")]
    sole = next(s for s in specs if s.name == "left_sole_box")
    np.testing.assert_allclose(sole.size, [0.11, 0.06, 0.01])
    np.testing.assert_allclose(sole.pos, [0.0, 0.0, -0.07])
    assert sole.collision and sole.type == "box"


def test_body_pose_sampler_writes_world_poses_into_a_channel_row(mj_scene):
    """sample() fills a preallocated row with xpos and xquat (w x y z) of the geom bodies."""
    data = mujoco.MjData(mj_scene)
    rng = np.random.default_rng(0)
    data.qpos[7:] = rng.uniform(-0.3, 0.3, mj_scene.nq - 7)
    data.qpos[3:7] = Rotation.random(random_state=1).as_quat(scalar_first=True)
    mujoco.mj_kinematics(mj_scene, data)
    sampler = BodyPoseSampler(mj_scene)
    assert "world" not in sampler.body_names and "pelvis" in sampler.body_names
    assert set(sampler.body_names) == {s.body for s in robot_geometry(mj_scene)} - {"world"}
    buffer = np.full((3, sampler.dim), np.nan)
    sampler.sample(data, buffer[1])
    poses = buffer[1].reshape(-1, 7)
    np.testing.assert_array_equal(poses[:, :3], data.xpos[sampler.body_ids])
    np.testing.assert_array_equal(poses[:, 3:], data.xquat[sampler.body_ids])
    assert np.isnan(buffer[[0, 2]]).all()
    with pytest.raises(ValueError, match="expected"):
        sampler.sample(data, buffer[1, :7])
    three = BodyPoseSampler(mj_scene)
    three.body_ids, three.dim = three.body_ids[:3], 21
    with pytest.raises(ValueError, match="contiguous"):
        three.sample(data, np.zeros((7, 4))[:, :3])  # (3, 7) only as a copy: writes would be lost


def test_robot_view_imports_mujoco_but_not_rerun():
    """mujoco_view feeds the recorder without importing rerun (only biped_dcm.recording does)."""
    code = (
        "import sys\n"
        "import biped_dcm.backends.mujoco_view\n"
        "assert 'mujoco' in sys.modules and 'rerun' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_quaternion_conversion_reorders_w_last():
    """MuJoCo w x y z becomes Rerun x y z w, batch-wise."""
    q = np.array([[0.1, 0.2, 0.3, 0.4], [1.0, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(q), [[0.2, 0.3, 0.4, 0.1], [0, 0, 0, 1.0]])


# ---------------------------------------------------------------------- robot recording


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory, mj_scene):
    """1 s of the perturbed stand keyframe recorded through a transforms channel."""
    model = mj_scene
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    # A tilted, turned base makes every quaternion component matter.
    data.qpos[3:7] = Rotation.from_euler("zyx", [0.7, 0.2, -0.1]).as_quat(scalar_first=True)
    ctrl0 = data.ctrl.copy()
    n, every = 1000, 10
    path = tmp_path_factory.mktemp("robot") / "robot.rrd"
    rec = Recorder(path, n, model.opt.timestep, flush_every=333)  # flushes off the grid
    sampler = BodyPoseSampler(model)
    rec.log_robot(robot_geometry(model))
    poses = rec.channel("world/robot", sampler.dim, "transforms", sampler.body_names, every)
    xmat = np.full((n, len(sampler.body_ids), 9), np.nan)
    for k in range(n):
        data.ctrl[:] = ctrl0 + 0.02 * np.sin(2 * np.pi * k * model.opt.timestep)
        mujoco.mj_step(model, data)
        if k % every == 0:
            sampler.sample(data, poses[k])
            xmat[k] = data.xmat[sampler.body_ids]
        rec.maybe_flush(k)
    rec.close(n)
    return path, sampler, poses.copy(), xmat, every, model.opt.timestep


def test_robot_shapes_are_logged_once_per_geom(robot_run, mj_scene):
    """Each drawn geom is a static entity world/robot/<body>/<geom>; the plane is world/floor."""
    path, *_ = robot_run
    rows = read_rrd(path)
    for g in robot_geometry(mj_scene):
        entity = "/world/floor" if g.type == "plane" else f"/world/robot/{g.body}/{g.name}"
        assert entity in rows, entity
        assert all(r.get("sim_time") is None for r in rows[entity])
    sole = static_value(rows["/world/robot/left_foot/left_sole_box"], "Boxes3D:half_sizes")
    np.testing.assert_allclose(sole, [[0.11, 0.06, 0.01]], rtol=1e-6)
    floor_center = static_value(rows["/world/floor"], "Boxes3D:centers")[0]
    floor_half = static_value(rows["/world/floor"], "Boxes3D:half_sizes")[0]
    assert floor_center[2] + floor_half[2] == pytest.approx(0.0, abs=1e-3)  # top at z = 0


def test_capsule_endpoints_match_the_mjcf_fromto(robot_run):
    """A Rerun capsule (origin, +z length) spans exactly the thigh's fromto in biped.xml."""
    path, *_ = robot_run
    rows = read_rrd(path)["/world/robot/left_thigh/capsule0"]
    start = np.array(static_value(rows, "Capsules3D:translations")[0])
    length = static_value(rows, "Capsules3D:lengths")[0]
    rot = _rotation_xyzw(static_value(rows, "Capsules3D:quaternions")[0])
    end = start + rot @ np.array([0.0, 0.0, length])
    ends = sorted([start[2], end[2]])
    np.testing.assert_allclose(ends, [-0.40, -0.04], atol=1e-6)  # fromto="0 0 -0.04 0 0 -0.40"
    np.testing.assert_allclose([start[:2], end[:2]], 0.0, atol=1e-6)
    assert static_value(rows, "Capsules3D:radii") == [pytest.approx(0.045)]


def test_body_transforms_round_trip_at_the_decimated_rate(robot_run):
    """Each body gets one Transform3D per 10 ticks; translation and rotation match MuJoCo's."""
    path, sampler, poses, xmat, every, dt = robot_run
    rows = read_rrd(path)
    n = len(poses)
    for b, name in enumerate(sampler.body_names):
        got = timed(rows[f"/world/robot/{name}"])
        assert [seconds(r) for r in got] == pytest.approx(np.arange(0, n, every) * dt)
        ticks = np.arange(0, n, every)
        trans = np.array([r["Transform3D:translation"][0] for r in got])
        np.testing.assert_allclose(trans, poses[ticks, 7 * b : 7 * b + 3], atol=1e-6)
        for r, k in zip(got, ticks, strict=True):
            # scipy reads x y z w: this fails if the w x y z order leaked through.
            rot = _rotation_xyzw(r["Transform3D:quaternion"][0])
            np.testing.assert_allclose(rot, xmat[k, b].reshape(3, 3), atol=1e-6)
    pelvis = timed(rows["/world/robot/pelvis"])[0]["Transform3D:quaternion"][0]
    assert abs(pelvis[3]) < 0.99  # the base really is turned: a swapped w would show


def test_robot_plots_get_distinct_colours_by_joint_and_side(tmp_path):
    """The backend's joint and contact series are told apart without passing colours."""
    path = tmp_path / "plots.rrd"
    rec = Recorder(path, 10, 0.001)
    rec.channel("plots/joints/angle", 12, names=list(JOINT_NAMES))
    rec.channel("plots/contact/left_fz", 1)
    rec.channel("plots/contact/right_fz", 1)
    rec.channel("plots/com", 3, names=["x", "y", "z"])
    rec.close(10)
    rows = read_rrd(path)
    joints = static_value(rows["/plots/joints/angle"], "SeriesLines:colors")
    assert static_value(rows["/plots/joints/angle"], "SeriesLines:names") == list(JOINT_NAMES)
    assert len(set(joints)) == 12
    left, right = (
        static_value(rows[f"/plots/contact/{s}_fz"], "SeriesLines:colors") for s in SIDES
    )
    assert left != right
    assert len(set(static_value(rows["/plots/com"], "SeriesLines:colors"))) == 3


def test_transforms_channel_validates_its_body_names(tmp_path):
    """A transforms channel needs 7 numbers per named body; unknown kinds are refused."""
    rec = Recorder(tmp_path / "r.rrd", 10, 0.001)
    with pytest.raises(ValueError, match="7"):
        rec.channel("world/robot", 13, "transforms", names=["a", "b"])
    with pytest.raises(ValueError, match="transforms"):
        rec.channel("world/x", 3, "mesh")
    rec.close(0)


def test_null_recorder_accepts_the_robot_api():
    """--no-rrd: log_robot and transforms channels are accepted and write nothing."""
    rec = NullRecorder(5, 0.001)
    rec.log_robot([])
    buf = rec.channel("world/robot", 14, "transforms", names=["a", "b"], every=10, colors=None)
    assert buf.shape == (5, 14)
    rec.send_blueprint(standard_blueprint(extra_3d=True))
    rec.close(5)


# ---------------------------------------------------------------------- CLI runs


@pytest.fixture(scope="module")
def fig10(tmp_path_factory):
    """The paper's Fig. 10 scenario run through the CLI, with its recording and results."""
    out = tmp_path_factory.mktemp("fig10")
    assert main(["run", str(FIG10), "--out", str(out), "--quiet"]) == 0
    rrd = out / "paper_fig10_push_tracking.rrd"
    result = json.loads((out / "paper_fig10_push_tracking.json").read_text())
    return read_rrd(rrd), result, rrd


def test_cli_run_records_dcm_zmp_and_footprints(fig10):
    """A run holds the DCM/ZMP plots at 1 kHz, the 3D points at 100 Hz and the footprints."""
    rows, result, _ = fig10
    for entity in ("/plots/dcm_x", "/plots/dcm_y", "/plots/zmp/x", "/plots/zmp/y"):
        assert len(timed(rows[entity])) == FIG10_TICKS, entity
    for entity in ("/world/dcm/planned", "/world/dcm/measured", "/world/zmp/command", "/world/cop"):
        assert len(timed(rows[entity])) == (FIG10_TICKS + 9) // 10, entity
    footprints = static_value(rows["/world/footprints"], "Boxes3D:centers")
    assert len(footprints) == len(result["steps"]) == 6
    planned_path = static_value(rows["/world/dcm/planned_path"], "LineStrips3D:strips")
    assert len(planned_path) == 1 and len(planned_path[0]) > 100


def test_zmp_plot_splits_per_axis_with_distinct_colours(fig10):
    """plots/zmp/x and /y hold planned, command and CoP, each series its own colour."""
    rows, _, _ = fig10
    for axis in ("x", "y"):
        r = rows[f"/plots/zmp/{axis}"]
        assert static_value(r, "SeriesLines:names") == ["planned", "command", "CoP"]
        assert len(set(static_value(r, "SeriesLines:colors"))) == 3
        values = np.array([row["Scalars:scalars"] for row in timed(r)])
        # LIP: the CoP is the ZMP commanded one tick before; all start at footprint 0.
        np.testing.assert_allclose(values[1:, 2], values[:-1, 1], atol=1e-15)
        np.testing.assert_allclose(values[0], 0.0, atol=1e-9)
    for entity in ("/plots/dcm_x", "/plots/dcm_y"):
        assert static_value(rows[entity], "SeriesLines:names") == ["planned", "measured"]
        assert len(set(static_value(rows[entity], "SeriesLines:colors"))) == 2


def test_the_clamp_plot_is_nonzero_exactly_on_the_saturated_ticks(tmp_path):
    """plots/zmp_clamped: how far outside the support the controller wanted the ZMP, one
    row a tick, zero but on the ticks the run counts as saturated (the point mass's 18 N s
    push, which its ankle cannot take), and there the distance between the two ZMPs."""
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "lip_stepping_push_forward_tracking.toml")
    rrd = tmp_path / "clamp.rrd"
    rec = Recorder(rrd, n_ticks_for(sc), sc.sim.dt)
    log = run_scenario(sc, rec)
    values = np.array(
        [row["Scalars:scalars"][0] for row in timed(read_rrd(rrd)["/plots/zmp_clamped"])]
    )
    assert len(values) == log.ticks and np.all(values >= 0.0)
    saturated = log.saturated[: log.ticks]
    assert saturated.sum() > 100
    np.testing.assert_array_equal(values > 0.0, saturated)
    cut = log.zmp_wanted[: log.ticks] - log.zmp_command[: log.ticks]
    np.testing.assert_allclose(values, np.hypot(cut[:, 0], cut[:, 1]), rtol=1e-12, atol=0)


def test_push_arrow_is_drawn_only_while_the_push_acts(fig10):
    """world/push has an arrow at 0.40 <= t < 0.50 s (the push window) and none elsewhere."""
    rows, _, _ = fig10
    drawn = [seconds(r) for r in timed(rows["/world/push"]) if r["Arrows3D:vectors"]]
    np.testing.assert_allclose(drawn, np.arange(0.40, 0.495, 0.01), atol=1e-9)


def test_resolved_scenario_and_layout_are_stored(fig10):
    """The recording carries the resolved scenario document and a blueprint."""
    rows, result, rrd = fig10
    [text] = static_value(rows["/scenario"], "TextDocument:text")
    resolved = json.loads(text.split("```json\n", 1)[1].split("\n```", 1)[0])
    assert resolved["name"] == "paper_fig10_push_tracking"
    assert resolved["controller_resolved"]["b"] == pytest.approx(1.1)
    assert "[[push]]" in text  # the TOML source follows
    assert RrdReader(rrd).blueprints()
    events = [r["TextLog:text"][0] for r in timed(rows["/events"])]
    assert any("push 0 starts" in e for e in events)


def test_standard_blueprint_waits_for_footprints_to_frame_the_top_view():
    """Without footprints the layout is deferred; with them the top eye is above their centre."""
    assert standard_blueprint().footprints is None
    bp = standard_blueprint(footprints=np.array([[0.0, 0.0], [1.0, 0.4]]))
    assert isinstance(bp, StandardBlueprint)
    np.testing.assert_allclose(bp.footprints.mean(axis=0), [0.5, 0.2])


def test_interrupted_run_leaves_a_readable_partial_recording(tmp_path, monkeypatch, capsys):
    """Ctrl-C inside the loop: exit 130, partial JSON, and an .rrd with every tick up to it."""
    stop_at = 2345  # past the first flush (2000 ticks), not on a 10-tick boundary
    original = LipBackend.advance

    def advance(self, zmp, push_force):
        if self.tick == stop_at:
            raise KeyboardInterrupt
        original(self, zmp, push_force)

    monkeypatch.setattr(LipBackend, "advance", advance)
    assert main(["run", str(FIG10), "--out", str(tmp_path), "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    result = json.loads((tmp_path / "paper_fig10_push_tracking.json").read_text())
    assert result["interrupted"] and not result["passed"]
    ticks = stop_at + 1  # the interrupted tick was measured and logged before advance
    assert result["sim_time"] == pytest.approx(ticks * 0.001)
    rows = read_rrd(tmp_path / "paper_fig10_push_tracking.rrd")
    dcm = timed(rows["/plots/dcm_x"])
    assert len(dcm) == ticks
    assert seconds(dcm[-1]) == pytest.approx(stop_at * 0.001)
    assert len(timed(rows["/world/dcm/measured"])) == (ticks + 9) // 10
    assert static_value(rows["/world/footprints"], "Boxes3D:centers")


# ---------------------------------------------------------------------- the estimate

SHORT_WALK = """\
name = "short_walk"
backend = "mujoco"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.1, -0.3], [0.2, 0.0]]
step_time = 0.5
double_support = 0.1
[controller]
kind = "tracking"
[sim]
settle = 0.1
[robot]
weight_shift = 0.2
"""
ESTIMATE_PLOTS = ("dcm_x", "dcm_y", "com_x", "com_y", "error", "tilt", "contact")
SENSOR_PLOTS = ("gyro", "accel", "ankle_force", "ankle_torque", "encoders")


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory):
    """A short robot walk run through the CLI on the default (kinematic-inertial)
    estimator: its recording's rows and its results."""
    out = tmp_path_factory.mktemp("short_walk")
    path = out / "short_walk.toml"
    path.write_text(SHORT_WALK, encoding="utf-8")
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "short_walk.json").read_text())
    return read_rrd(out / "short_walk.rrd"), result


def _scalars(rows: list[dict]) -> np.ndarray:
    return np.array([r["Scalars:scalars"] for r in timed(rows)], dtype=float)


def test_estimate_and_sensor_channels_are_recorded_every_tick(short_walk):
    """The estimate against the truth and the raw sensor readings: one row a tick."""
    rows, result = short_walk
    ticks = round(result["sim_time"] / 0.001)
    assert result["sensing"]["estimator"] == "kinematic_inertial"
    assert result["recovery"] == {
        "dcm_error": 0.01, "sole_slip": 0.01, "sole_tilt": 0.1, "swing_impulse": 1.0,
        "sole_overlap": 0.0,
    }  # fmt: skip
    for name in ESTIMATE_PLOTS:
        assert len(timed(rows[f"/plots/estimate/{name}"])) == ticks, name
    for name in SENSOR_PLOTS:
        assert len(timed(rows[f"/plots/sensors/{name}"])) == ticks, name


def test_recorded_estimation_error_is_the_runs_estimate_metrics(short_walk):
    """The recorded error is |estimated - true| of the recorded DCMs (their true DCM read
    from MuJoCo's state by the recording itself), and over the run it gives the results'
    estimate_dcm_error_rms, _max and estimate_tilt_error_max; the estimate differs from
    the truth."""
    rows, result = short_walk
    m = result["metrics"]
    dx, dy = _scalars(rows["/plots/estimate/dcm_x"]), _scalars(rows["/plots/estimate/dcm_y"])
    err = _scalars(rows["/plots/estimate/error"])
    e = np.hypot(dx[:, 1] - dx[:, 0], dy[:, 1] - dy[:, 0])
    np.testing.assert_allclose(err[:, 0], e, atol=1e-12)
    assert np.sqrt(np.mean(e**2)) == pytest.approx(m["estimate_dcm_error_rms"], rel=1e-9)
    assert e.max() == pytest.approx(m["estimate_dcm_error_max"], rel=1e-9)
    assert e.max() > 0.0
    tilt = _scalars(rows["/plots/estimate/tilt"])
    assert tilt[:, 2].max() == pytest.approx(m["estimate_tilt_error_max"], rel=1e-6)


def test_recorded_contacts_sensed_against_mujocos(short_walk):
    """Per foot the sensed contact and MuJoCo's (0/1 left, 2/3 right; MuJoCo's at 0.9 of
    the height): both feet lift off and land (both states occur), and the sensed state is
    MuJoCo's on most ticks (the debouncing delays it by a few ticks at each switch)."""
    rows, _ = short_walk
    c = _scalars(rows["/plots/estimate/contact"])
    for k in range(2):
        sensed = c[:, 2 * k] - 2.0 * k
        mj = np.round((c[:, 2 * k + 1] - 2.0 * k) / 0.9, 9)
        assert set(np.unique(sensed)) == {0.0, 1.0}, k
        np.testing.assert_allclose(np.unique(mj), [0.0, 1.0])
        assert (sensed == mj).mean() > 0.9, (k, (sensed == mj).mean())


def test_recorded_encoders_are_the_sensor_models_rounded_readings(short_walk):
    """The encoder readings recorded are the sensor model's: multiples of the encoder
    resolution, within a few of its quanta of MuJoCo's joint angles (noise, rounding
    and the 2 ms latency), and not equal to them."""
    rows, result = short_walk
    quantum = result["sensing"]["encoder_resolution"] * result["sensing"]["noise_scale"]
    enc = _scalars(rows["/plots/sensors/encoders"])
    true = _scalars(rows["/plots/joints/angle"])
    np.testing.assert_allclose(enc / quantum, np.round(enc / quantum), atol=1e-6)
    diff = np.abs(enc - true)
    assert diff.max() < 0.02 and diff.mean() > 1e-5, (diff.max(), diff.mean())


def test_the_console_script_ends_at_once_with_everything_written(tmp_path):
    """``biped-dcm`` (:func:`biped_dcm.cli.entry`) ends the process without the
    interpreter's teardown: the recording and the results JSON it leaves are the same
    as those of :func:`~biped_dcm.cli.main` in a process that shuts down the usual way
    (every entity with as many rows, the same simulated results)."""
    scenario = str(ROOT / "scenarios" / "lip_stepping_small_push.toml")
    runs = {}
    for how, code in [
        ("entry", "import sys; sys.argv = ['biped-dcm', *sys.argv[1:]]\n"
                  "from biped_dcm.cli import entry; entry()"),
        ("main", "import sys\nfrom biped_dcm.cli import main; sys.exit(main(sys.argv[1:]))"),
    ]:  # fmt: skip
        out = tmp_path / how
        proc = subprocess.run(
            [sys.executable, "-c", code, "run", scenario, "--out", str(out), "--quiet"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        result = json.loads((out / "lip_stepping_small_push.json").read_text())
        rows = read_rrd(out / "lip_stepping_small_push.rrd")
        runs[how] = (result, {path: len(r) for path, r in rows.items()})
    (fast, fast_rows), (slow, slow_rows) = runs["entry"], runs["main"]
    assert fast_rows == slow_rows and len(fast_rows) > 10
    assert (
        fast["steps"] == slow["steps"]
        and fast["metrics"]["dcm_error_max"] == slow["metrics"]["dcm_error_max"]
    )


def test_sends_are_paced_in_wall_time_unless_a_tick_count_is_given(tmp_path):
    """By default a send waits for ``flush_seconds`` of wall time since the last one; with
    ``flush_every`` it comes every that many ticks, whatever the time. Every row reaches
    the file at close either way."""
    n = 300

    def run(**pace) -> tuple[list[int], int]:
        path = tmp_path / f"{len(list(tmp_path.iterdir()))}.rrd"
        rec = Recorder(path, n, 0.001, **pace)
        ch = rec.channel("plots/x", 1)
        sent = []
        for k in range(n):
            ch[k] = k
            if k % 100 == 99:
                rec.maybe_flush(k + 1)
                sent.append(rec.rows_sent)
        rec.close(n)
        return sent, len(timed(read_rrd(path)["/plots/x"]))

    assert run(flush_seconds=0.0) == ([100, 200, 300], n)  # every ask is due
    assert run(flush_seconds=1e9) == ([0, 0, 0], n)  # none due: all at close
    assert run(flush_every=200, flush_seconds=0.0) == ([0, 200, 200], n)


def test_a_polygon_is_sent_when_it_changes_wherever_the_sends_cut_the_run(tmp_path):
    """A strip3d channel sends a row only when it differs from the one before, across
    sends too: the recording is the same whether the rows go in one send or in many (it
    got a row more at each send's start before)."""
    square = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0.1, 0], [0, 0.1, 0]], dtype=float)
    changes = (0, 37, 38, 90)  # the polygon moves on these ticks

    def record(flush_every: int) -> list[dict]:
        path = tmp_path / f"strips-{flush_every}.rrd"
        rec = Recorder(path, 120, 0.001, flush_every=flush_every)
        strip = rec.channel("world/support", 12, "strip3d")
        shift = 0.0
        for k in range(120):
            shift += 0.05 * (k in changes)
            strip[k] = (square + shift).ravel()
            rec.maybe_flush(k + 1)
        rec.close(120)
        return timed(read_rrd(path)["/world/support"])

    whole, cut = record(1000), record(7)
    assert [seconds(r) for r in whole] == pytest.approx([k * 0.001 for k in changes])
    assert [(seconds(r), r["LineStrips3D:strips"]) for r in cut] == [
        (seconds(r), r["LineStrips3D:strips"]) for r in whole
    ]
