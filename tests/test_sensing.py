"""The robot's sensing: the sensor readout and model (noise, bias, quantisation, latency
against their settings), the kinematic-inertial estimator against MuJoCo's true state on a
recorded walk, contact detection against MuJoCo's contacts, the compiled kernels against
their numpy reference, determinism, and the ``[sensing]`` table's validation.

The recorded walk: 2 steps at T = 0.6 s under the tracking controller (ground-truth loop),
recorded once per module with the exact sensor readings at every tick; the estimator runs
on it offline.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from biped_dcm.backends.mujoco_replay import record_run
from biped_dcm.errors import ScenarioError
from biped_dcm.robot.model import JOINT_NAMES, SIDES, load_mujoco
from biped_dcm.scenario import parse_scenario
from biped_dcm.sensing.estimator import (
    CONTACT_DEBOUNCE_OFF,
    CONTACT_DEBOUNCE_ON,
    COP_MIN_LOAD,
    VELOCITY_FUSION_TAU,
    GroundTruthEstimator,
    KinematicInertialEstimator,
    debounce_ticks,
    fusion_weight,
)
from biped_dcm.sensing.offline import replay
from biped_dcm.sensing.sensors import SensorLayout, SensorModel
from biped_dcm.sensing.settings import SENSOR_FIGURES, SensingSpec

WALK = """
name = "walk2"
backend = "mujoco"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.15, 0.3], [0.3, 0.0]]
step_time = 0.6
double_support = 0.1
[controller]
kind = "tracking"
[sim]
settle = 0.2
[robot]
weight_shift = 0.5
"""
EXACT = replace(SensingSpec(), noise_scale=0.0, latency=0.0)


def walk_scenario(extra: str = ""):
    text = WALK + extra
    return parse_scenario(tomllib.loads(text), "<walk2>", text)


@pytest.fixture(scope="module")
def rec():
    # The walk closed on MuJoCo's true state: the motion the estimator is replayed on does
    # not depend on the estimator under test.
    r = record_run(walk_scenario('[sensing]\nestimator = "ground_truth"\n'))
    assert not r.fell
    return r


@pytest.fixture(scope="module")
def mj():
    return load_mujoco(scene=True)


# --------------------------------------------------------------------------- readout


def test_layout_finds_every_sensor_by_name_and_the_joint_sensors_read_the_joints(rec, mj):
    """The layout's addresses are MuJoCo's own (by name); on every recorded tick the joint
    sensors equal qpos / qvel of their joints and the orientation sensor the pelvis
    quaternion, exactly."""
    model, _ = mj
    lay = SensorLayout(model)
    for k, j in enumerate(JOINT_NAMES):
        assert lay.joint_pos[k] == model.sensor_adr[model.sensor(f"{j}_pos").id]
    jid = [model.joint(j).id for j in JOINT_NAMES]
    np.testing.assert_array_equal(
        rec.sensordata[:, lay.joint_pos], rec.qpos[:, model.jnt_qposadr[jid]]
    )
    np.testing.assert_array_equal(
        rec.sensordata[:, lay.joint_vel], rec.qvel[:, model.jnt_dofadr[jid]]
    )
    np.testing.assert_allclose(rec.sensordata[:, lay.quat], rec.qpos[:, 3:7], atol=1e-12)


def test_the_joint_sensors_do_not_change_the_physics(mj):
    """Sensors are outputs only: the robot with and without them steps identically."""
    model, data = mj
    spec = mujoco.MjSpec.from_file(str(__import__("biped_dcm.robot.model").robot.model.SCENE_XML))
    for s in list(spec.sensors):
        if s.name.endswith(("_pos", "_vel")):
            spec.delete(s)
    bare = spec.compile()
    assert bare.nsensordata == model.nsensordata - 24
    runs = []
    for m in (model, bare):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        for _ in range(300):
            mujoco.mj_step(m, d)
        runs.append(d.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


# --------------------------------------------------------------------------- sensor model


def _constant_frame(lay: SensorLayout) -> np.ndarray:
    y = np.linspace(-1.0, 1.0, lay.size)
    y[lay.quat] = (1.0, 0.0, 0.0, 0.0)
    return y


def test_noise_sigma_and_gyro_bias_match_the_settings(mj):
    """Over 20 000 samples of a constant reading, each channel's noise has the standard
    deviation of its setting (3 %: the sample sigma's own spread is 0.5 %), the gyroscope's
    mean error is its drawn bias (4 standard errors), other channels are unbiased, and the
    encoders read whole multiples of their resolution."""
    model, _ = mj
    lay = SensorLayout(model)
    spec = replace(SensingSpec(), latency=0.0, encoder_resolution=0.0, seed=3)
    sm = SensorModel(lay, spec, 0.001)
    y0 = _constant_frame(lay)
    n = 20000
    out = np.array([sm.sample(y0).copy() for _ in range(n)])
    err = out - y0
    channels = {
        "gyro_noise": lay.gyro, "accel_noise": lay.accel, "encoder_noise": lay.joint_pos,
        "joint_velocity_noise": lay.joint_vel, "force_noise": np.concatenate(
            [lay.force[s] for s in SIDES]), "torque_noise": np.concatenate(
            [lay.torque[s] for s in SIDES]),
    }  # fmt: skip
    for name, idx in channels.items():
        sigma = getattr(spec, name)
        np.testing.assert_allclose(err[:, idx].std(axis=0), sigma, rtol=0.03, err_msg=name)
    bias = sm.bias[lay.gyro]
    assert np.all(bias != 0.0) and np.max(np.abs(bias)) < 5 * spec.gyro_bias
    np.testing.assert_allclose(
        err[:, lay.gyro].mean(axis=0), bias, atol=4 * spec.gyro_noise / math.sqrt(n)
    )
    others = np.setdiff1d(np.arange(lay.size), np.concatenate((lay.gyro, lay.quat)))
    stderr = np.maximum(sm.sigma[others], 1e-300) / math.sqrt(n)
    assert np.all(np.abs(err[:, others].mean(axis=0)) <= 4.5 * stderr)
    # The orientation: a small rotation of about orientation_noise per axis.
    angle = 2.0 * np.linalg.norm(out[:, lay.quat][:, 1:], axis=1)
    np.testing.assert_allclose(
        np.sqrt(np.mean(angle**2)), math.sqrt(3) * spec.orientation_noise, rtol=0.03
    )
    # Quantised encoders: whole counts, off the true angle by at most half a count plus noise.
    q = replace(spec, encoder_resolution=2 * math.pi / 4096, encoder_noise=0.0)
    sq = SensorModel(lay, q, 0.001)
    enc = sq.sample(y0)[lay.joint_pos]
    counts = enc / q.encoder_resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.max(np.abs(enc - y0[lay.joint_pos])) <= 0.5 * q.encoder_resolution + 1e-15


def test_gyro_bias_spread_over_seeds_matches_its_setting(mj):
    """Across 400 seeds the drawn gyroscope biases have the standard deviation of
    ``gyro_bias`` (15 %), and ``noise_scale`` multiplies every noise figure."""
    model, _ = mj
    lay = SensorLayout(model)
    biases = np.array(
        [SensorModel(lay, replace(SensingSpec(), seed=s), 0.001).bias[lay.gyro] for s in range(400)]
    )
    assert biases.std() == pytest.approx(SensingSpec().gyro_bias, rel=0.15)
    one = SensorModel(lay, SensingSpec(), 0.001)
    three = SensorModel(lay, replace(SensingSpec(), noise_scale=3.0), 0.001)
    np.testing.assert_allclose(three.sigma, 3.0 * one.sigma)
    np.testing.assert_allclose(three.bias, 3.0 * one.bias)
    assert three.quantum == pytest.approx(3.0 * one.quantum)
    zero = SensorModel(lay, replace(SensingSpec(), noise_scale=0.0), 0.001)
    y0 = _constant_frame(lay)
    np.testing.assert_array_equal(zero.sample(y0), y0)


@pytest.mark.parametrize("latency, ticks", [(0.0, 0), (0.001, 1), (0.005, 5)])
def test_latency_is_whole_ticks(mj, latency, ticks):
    """A ramp through the noiseless model comes out ``latency / dt`` ticks late (the first
    reading until one is that old)."""
    model, _ = mj
    lay = SensorLayout(model)
    sm = SensorModel(lay, replace(SensingSpec(), noise_scale=0.0, latency=latency), 0.001)
    y0 = _constant_frame(lay)
    mask = np.ones(lay.size, dtype=bool)
    mask[lay.quat] = False
    for i in range(20):
        out = sm.sample(y0 + i * mask)
        np.testing.assert_array_equal(out[mask], (y0 + max(i - ticks, 0) * mask)[mask])


def test_compiled_sensor_model_is_its_numpy_reference(rec, mj):
    """The compiled sensor model and the numpy one give the same bits on the walk."""
    model, _ = mj
    lay = SensorLayout(model)
    a = SensorModel(lay, SensingSpec(), 0.001)
    b = SensorModel(lay, SensingSpec(), 0.001, compiled=False)
    for row in rec.sensordata:
        np.testing.assert_array_equal(a.sample(row), b.sample(row))


# --------------------------------------------------------------------------- estimator


@pytest.fixture(scope="module")
def default_replay(rec):
    return replay(rec, SensingSpec())


def test_estimate_against_the_truth_at_default_noise(default_replay):
    """At the default sensing, over the walk: estimated DCM within 5 mm RMS of the true
    DCM, COM within 2 mm RMS, pelvis tilt within 2 mrad at every tick."""
    f = default_replay.figures()
    assert f["estimate_dcm_error_rms"] <= 0.005, f
    assert f["estimate_com_error_rms"] <= 0.002, f
    assert f["estimate_tilt_error_max"] <= 0.002, f


def test_noiseless_sensors_give_a_near_exact_estimate(rec):
    """With exact readings and no latency the estimate is within 1 mm (DCM, COM RMS) and
    1.5 mrad (tilt) of the truth. What is left is the flat-foot assumption of the anchor
    (the loaded stance sole itself tilts by up to ~0.7 mrad in this walk, measured) and
    the odometry of the anchored soles."""
    f = replay(rec, EXACT).figures()
    assert f["estimate_dcm_error_rms"] <= 0.001, f
    assert f["estimate_com_error_rms"] <= 0.001, f
    assert f["estimate_tilt_error_max"] <= 1.5e-3, f


def test_latency_prediction_removes_most_of_the_delay_error(rec):
    """With 10 ms of latency (noiseless), carrying the estimate forward over the latency
    (Newton with the sensed ground force) cuts the DCM error to less than a third."""
    late = replace(EXACT, latency=0.01)
    with_p = replay(rec, late, predict=True).figures()["estimate_dcm_error_rms"]
    without = replay(rec, late, predict=False).figures()["estimate_dcm_error_rms"]
    assert with_p < without / 3, (with_p, without)


def test_contact_detection_against_mujocos_contacts(rec, default_replay):
    """At the default sensing, a foot MuJoCo loads with more than 60 N for the last
    debounce period is sensed in contact; a sole off the floor for the last few ticks is
    sensed out of contact (99.5 % of such ticks each; both kinds occur). Noiseless, the
    sensed load of the stance foot in single support is MuJoCo's contact force to 3 N + 2 %
    (the F/T sensor reads the foot's own inertia too)."""
    est = default_replay.contact
    exact = replay(rec, EXACT)
    t = rec.t
    for k in range(2):
        fz, touching = rec.foot_fz[:, k], rec.sole_contact[:, k]
        w_on = debounce_ticks(CONTACT_DEBOUNCE_ON, rec.dt) + 2
        w_off = debounce_ticks(CONTACT_DEBOUNCE_OFF, rec.dt) + 2
        on = np.array([i >= w_on and fz[i - w_on : i + 1].min() > 60.0
                       for i in range(len(t))])  # fmt: skip
        off = np.array([i >= w_off and not touching[i - w_off : i + 1].any()
                        for i in range(len(t))])  # fmt: skip
        assert on.sum() > 500 and off.sum() > 300, (on.sum(), off.sum())
        assert est[on, k].mean() >= 0.995, (k, est[on, k].mean())
        assert (~est[off, k]).mean() >= 0.995, (k, (~est[off, k]).mean())
        single = on & (rec.foot_fz[:, 1 - k] == 0.0) & (t >= 0)
        assert single.sum() > 200
        np.testing.assert_allclose(exact.foot_fz[single, k], fz[single], rtol=0.02, atol=3.0)


def test_sensed_cop_against_mujocos_contacts(rec):
    """Noiseless, the CoP from the ankle F/T sensors (placed by the estimated soles) is
    MuJoCo's contact CoP to 0.5 mm at half and 2 mm at 95 % of the loaded ticks, leaving
    out the ticks where a foot carries a little load (0 to 20 N): a foot under
    ``COP_MIN_LOAD`` is not counted (its F/T cannot tell a light touch from its own
    inertia), which shifts the CoP by up to 10 N x 0.3 m / 260 N ~ 1 cm there. The last
    few per cent are the touch-down and lift-off transients (measured: up to ~2.5 cm for a
    few ticks), when the foot's own inertia is in its F/T reading."""
    r = replay(rec, EXACT)
    light = ((rec.foot_fz > 0.0) & (rec.foot_fz < 2 * COP_MIN_LOAD)).any(axis=1)
    ok = np.isfinite(rec.cop[:, 0]) & np.isfinite(r.cop[:, 0]) & ~light
    err = np.linalg.norm(r.cop[ok] - rec.cop[ok], axis=1)
    assert ok.sum() > 1000
    assert np.quantile(err, 0.5) <= 5e-4, np.quantile(err, 0.5)
    assert np.quantile(err, 0.95) <= 0.002, np.quantile(err, 0.95)


def test_compiled_estimator_is_its_numpy_reference(rec, mj):
    """The compiled estimator and its numpy reference agree to 1e-9 on the walk, and the
    contacts and anchors exactly."""
    model, data = mj
    from biped_dcm.robot.model import robot_model

    robot = robot_model()
    a = KinematicInertialEstimator(robot, model, SensingSpec(), rec.dt, rec.omega)
    b = KinematicInertialEstimator(robot, model, SensingSpec(), rec.dt, rec.omega, compiled=False)
    data.qpos[:] = rec.qpos[0]
    mujoco.mj_kinematics(model, data)
    a.reset(data)
    b.reset(data)
    for i in range(0, len(rec.t)):
        y = a.sensors.sample(rec.sensordata[i])
        ea, eb = a.update_from_sensors(rec.t[i], y), b.update_from_sensors(rec.t[i], y)
        for name in ("q", "v", "com", "com_vel", "dcm", "cop"):
            np.testing.assert_allclose(getattr(ea, name), getattr(eb, name), atol=1e-9)
        np.testing.assert_allclose(ea.foot_fz, eb.foot_fz, atol=1e-8)
        assert ea.contact == eb.contact and ea.anchor == eb.anchor, i


def test_estimator_constants_follow_the_tick():
    """The debouncing is the same time at any tick (10 / 3 ticks at 1 ms, 20 / 6 at 0.5
    ms), and two velocity-fusion steps at 0.5 ms weigh the inertial prediction as one at
    1 ms (the same time constant)."""
    assert [debounce_ticks(CONTACT_DEBOUNCE_ON, dt) for dt in (1e-3, 5e-4)] == [10, 20]
    assert [debounce_ticks(CONTACT_DEBOUNCE_OFF, dt) for dt in (1e-3, 5e-4)] == [3, 6]
    one, half = fusion_weight(VELOCITY_FUSION_TAU, 1e-3), fusion_weight(VELOCITY_FUSION_TAU, 5e-4)
    assert half**2 == pytest.approx(one, rel=1e-12)
    assert 0.97 < one < 0.99


def test_the_anchor_passes_once_a_step(rec, default_replay):
    """The anchor changes feet only when the other foot carries twice its load: on the
    recorded walk (weight shift, two steps, standing) once per shift of the weight, not
    each time the two sensed loads cross in double support (they do, many times)."""
    sides = np.array(default_replay.anchor)
    handovers = int((sides[1:] != sides[:-1]).sum())
    fz = default_replay.foot_fz
    crossings = int(np.sum(np.diff(np.sign(fz[:, 0] - fz[:, 1])) != 0))
    assert 2 <= handovers <= 5, handovers
    # Measured: 3 handovers; the loads cross 10 times on this walk since the whole-body
    # QP's swing-height and trunk-yaw weights (over 15 before: the walk, not the
    # estimator, changed), each crossing a handover for an anchor that follows the
    # larger load.
    assert crossings >= 3 * handovers, (handovers, crossings)


def test_the_loop_updates_the_estimator_once_a_tick_from_the_weight_shift_on():
    """Closed on the kinematic-inertial estimator, the estimate the robot's tick used at
    every tick (the weight shift's included) is, bit for bit, the estimator replayed
    offline on the sensor readings of those ticks, one update each: the weight shift
    does not update it an extra time at its start."""
    from biped_dcm.backends.mujoco_replay import RecordingBackend
    from biped_dcm.loop import build_plan, n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder

    class Spy(RecordingBackend):
        def __init__(self, *args) -> None:
            self.used: list[np.ndarray] = []
            super().__init__(*args)

        def _tick(self, zmp, push, est, support, judged) -> None:
            self.used.append(est.dcm.copy())
            super()._tick(zmp, push, est, support, judged)

    sc = walk_scenario()
    assert sc.sensing.estimator == "kinematic_inertial"
    backend = Spy(sc, build_plan(sc))
    run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt), backend=backend)
    r = backend.recording(False)
    assert (r.t < 0).sum() == round(1.0 / sc.sim.dt)  # the weight shift: 0.5 s + 0.5 s settle
    np.testing.assert_array_equal(np.array(backend.used), replay(r, sc.sensing).dcm)


def test_same_seed_same_estimate_other_seed_other_estimate(rec, default_replay):
    """The same seed gives the same estimate bit for bit; another seed a different one."""
    again = replay(rec, SensingSpec())
    np.testing.assert_array_equal(again.dcm, default_replay.dcm)
    np.testing.assert_array_equal(again.sensors, default_replay.sensors)
    other = replay(rec, replace(SensingSpec(), seed=1))
    assert not np.array_equal(other.dcm, default_replay.dcm)


def test_ground_truth_estimator_reads_mujocos_state(rec, mj):
    """The ground-truth estimator returns MuJoCo's COM, its velocity and DCM, and the
    Pinocchio state of qpos / qvel."""
    model, data = mj
    from biped_dcm.robot.model import robot_model

    robot = robot_model()
    gt = GroundTruthEstimator(robot, model, rec.omega)
    for i in range(0, len(rec.t), 97):
        data.qpos[:], data.qvel[:] = rec.qpos[i], rec.qvel[i]
        mujoco.mj_forward(model, data)
        e = gt.update(rec.t[i], data)
        np.testing.assert_allclose(e.com, rec.com[i], atol=1e-12)
        np.testing.assert_allclose(e.dcm, rec.com[i, :2] + rec.com_vel[i, :2] / rec.omega,
                                   atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(e.q, robot.qpos_mj_to_pin(rec.qpos[i]), atol=1e-12)


# --------------------------------------------------------------------------- [sensing]


@pytest.mark.parametrize(
    "text, key, shown",
    [
        ("latency = 0.0015", "sensing.latency", "0.0015"),
        ("latency = -0.001", "sensing.latency", "-0.001"),
        ("seed = -1", "sensing.seed", "-1"),
        ("seed = 1.5", "sensing.seed", "1.5"),
        ("noise_scale = -1", "sensing.noise_scale", "-1"),
        ('estimator = "kalman"', "sensing.estimator", "kalman"),
        ("gyro_noise = -0.1", "sensing.gyro_noise", "-0.1"),
        ('force_noise = "big"', "sensing.force_noise", "big"),
        ("force_noise = 1e308", "sensing.force_noise", "1e+308"),
        ("encoder_resolution = 2.0", "sensing.encoder_resolution", "2"),
        ("latency = 0.2", "sensing.latency", "0.2"),
        ("typo = 1", "sensing.typo", "unknown key"),
    ],
)
def test_bad_sensing_values_name_key_and_value(text, key, shown):
    with pytest.raises(ScenarioError) as exc:
        walk_scenario("[sensing]\n" + text)
    assert key in str(exc.value) and shown in str(exc.value)


def test_sensing_table_is_parsed_and_only_for_the_robot():
    sc = walk_scenario(
        '[sensing]\nseed = 7\nlatency = 0.005\nnoise_scale = 3\nestimator = "ground_truth"\n'
        + "".join(f"{k} = 0.5\n" for k in SENSOR_FIGURES)
    )
    s = sc.sensing
    assert (s.seed, s.latency, s.noise_scale, s.estimator) == (7, 0.005, 3.0, "ground_truth")
    assert all(getattr(s, k) == 0.5 for k in SENSOR_FIGURES)
    assert s.latency_ticks(0.001) == 5
    lip = WALK.replace('backend = "mujoco"', 'backend = "lip"').replace(
        "[robot]\nweight_shift = 0.5\n", ""
    )
    with pytest.raises(ScenarioError, match="sensing"):
        parse_scenario(tomllib.loads(lip + "[sensing]\nseed = 1\n"), "<lip>")


def test_bench_estimator_script_runs():
    """``scripts/bench_estimator.py`` with its smallest arguments runs and prints each part."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "bench_estimator.py"
    proc = subprocess.run(
        [sys.executable, str(script), "--ticks", "20", "--repeat", "1"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.endswith("us/tick")]
    assert len(rows) == 4 and all(float(r.split()[-2]) > 0 for r in rows), proc.stdout


def test_estimate_errors_are_zero_for_the_truth_and_measure_offsets():
    """EstimateErrors: the truth itself scores exactly 0; a known DCM, COM and tilt offset
    scores that offset."""
    from biped_dcm.sensing.errors import EstimateErrors

    truth = EstimateErrors()
    quat_wxyz = np.array([math.cos(0.1), math.sin(0.1), 0.0, 0.0])  # 0.2 rad about x
    quat_xyzw = quat_wxyz[[1, 2, 3, 0]]
    truth.add([[0.1, 0.2]] * 3, [[0.1, 0.2, 0.5]] * 3, [quat_xyzw] * 3, [[0.1, 0.2]] * 3,
              [[0.1, 0.2, 0.5]] * 3, [quat_wxyz] * 3)  # fmt: skip
    assert all(v == 0.0 for v in truth.metrics().values())
    off = EstimateErrors()
    level = np.array([0.0, 0.0, 0.0, 1.0])
    e_dcm, e_com, tilt = off.add(
        [[0.103, 0.204], [0.1, 0.2]],
        [[0.1, 0.2, 0.51], [0.1, 0.2, 0.5]],
        [level, level],
        [[0.1, 0.2], [0.1, 0.2]],
        [[0.1, 0.2, 0.5], [0.1, 0.2, 0.5]],
        [quat_wxyz, [1, 0, 0, 0]],
    )
    assert e_dcm == pytest.approx([0.005, 0.0]) and e_com == pytest.approx([0.01, 0.0])
    assert tilt == pytest.approx([0.2, 0.0])
    m = off.metrics()
    assert m["estimate_dcm_error_max"] == pytest.approx(0.005)
    assert m["estimate_dcm_error_rms"] == pytest.approx(0.005 / math.sqrt(2))
    assert m["estimate_com_error_rms"] == pytest.approx(0.01 / math.sqrt(2))
    assert m["estimate_tilt_error_max"] == pytest.approx(0.2)


@pytest.mark.parametrize("kind", ["tracking", "end_of_step"])
def test_heavy_sensing_walks_differ_from_the_section4_walks_only_in_their_sensing(kind):
    """The heavy-sensing scenarios (they must walk: ``biped-dcm check`` runs them) are the
    section-4 walks with noise_scale = 3 and 5 ms latency on the default estimator."""
    from biped_dcm.scenario import load_scenario

    root = Path(__file__).resolve().parents[1] / "scenarios"
    base = load_scenario(root / f"walk_section4_{kind}.toml")
    heavy = load_scenario(root / f"walk_section4_{kind}_heavy_sensing.toml")
    assert heavy.sensing == replace(base.sensing, noise_scale=3.0, latency=0.005)
    assert heavy.sensing.estimator == "kinematic_inertial"
    assert heavy.expect.outcome == "recover"
    for field in ("backend", "model", "plan", "controller", "robot", "pushes", "sim"):
        assert getattr(heavy, field) == getattr(base, field), field


@pytest.mark.parametrize("estimator", ["kinematic_inertial", "ground_truth"])
def test_the_run_is_judged_on_the_true_dcm_not_on_the_estimate(estimator):
    """The loop logs what the controller was given (``dcm_measured``, the estimate) and
    MuJoCo's state (``dcm_true``); ``dcm_error_*`` and the steps' end errors come from the
    truth. Two independent computations agree: the backend's estimate error (its own
    accumulator, per observe) is the RMS of the two logged columns' difference."""
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder
    from biped_dcm.results import summarize

    sc = walk_scenario(f'[sensing]\nestimator = "{estimator}"\n')
    log = run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt))
    n = log.ticks
    assert not log.fell and n == n_ticks_for(sc)
    m = summarize(log)["metrics"]
    est, true, plan = log.dcm_measured[:n], log.dcm_true[:n], log.dcm_planned[:n]
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e**2, axis=1))))  # noqa: E731
    assert m["dcm_error_rms"] == pytest.approx(rms(true - plan), rel=1e-12)
    assert m["estimate_dcm_error_rms"] == pytest.approx(rms(est - true), rel=1e-9, abs=1e-15)
    if estimator == "ground_truth":
        assert np.array_equal(est, true)
    else:
        assert 1e-4 < rms(est - true) < 5e-3
        assert m["dcm_error_rms"] != pytest.approx(rms(est - plan), rel=1e-3)
