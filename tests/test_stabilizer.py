"""The position joint level's stabiliser, piece by piece against closed forms, hand
computations and MuJoCo (biped_dcm/robot/stabilizer.py, the ankle torques of
biped_dcm/robot/reference_dynamics.py), and the position joint level on the robot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from biped_dcm.robot.reference_dynamics import AnkleTorques
from biped_dcm.robot.stabilizer import (
    ComReference,
    ForceDifference,
    ForceDifferenceGains,
    LeakyAdmittance,
    load_share,
    split_cop,
)

ROOT = Path(__file__).resolve().parents[1]
DT = 0.001
OMEGA = 4.15


def test_admittance_step_response_is_the_first_order_closed_form():
    """x' = k e - x / T from 0 under a held error: x(t) = k T e (1 - exp(-t/T)), to
    rounding, at every tick; and the steady state k T e."""
    k, leak, e = 3e-4, 0.2, 50.0
    law = LeakyAdmittance(k, leak, limit=1.0)
    for i in range(1, 2001):
        x = law.update(e, DT)[0]
        t = i * DT
        assert x == pytest.approx(k * leak * e * (1.0 - math.exp(-t / leak)), rel=1e-9)
    assert x == pytest.approx(k * leak * e, rel=1e-4)  # 10 time constants


def test_admittance_against_forward_euler_integration():
    """The exact step agrees with a fine explicit integration of x' = k e(t) - x / T for
    an error that changes every tick (held over each)."""
    k, leak = 2.0, 0.3
    law = LeakyAdmittance(k, leak, limit=10.0, size=2)
    x = np.zeros(2)
    sub = 1000
    for i in range(500):
        e = np.array([math.sin(7.0 * i * DT), math.cos(3.0 * i * DT)])
        for _ in range(sub):
            x += (k * e - x / leak) * (DT / sub)
        law.update(e, DT)
    np.testing.assert_allclose(law.x, x, rtol=1e-5, atol=1e-9)


def test_admittance_is_clamped_and_relaxes_to_zero():
    law = LeakyAdmittance(1.0, 1.0, limit=0.02)
    for _ in range(5000):
        law.update(1.0, DT)
    assert law.x[0] == 0.02
    for _ in range(3000):
        law.relax(DT)
    assert law.x[0] == pytest.approx(0.02 * math.exp(-3.0), rel=1e-9)


def test_leak_must_be_positive():
    with pytest.raises(ValueError, match="leak"):
        LeakyAdmittance(1.0, 0.0, 1.0)


def test_com_reference_without_admittance_is_the_lip_closed_form():
    """With the measured ZMP on the command (or none), the reference is the LIP:
    c(t) = p + (c0 - p) cosh(w t) + v0/w sinh(w t), over many ticks."""
    c0, v0, p = np.array([0.01, -0.02]), np.array([0.1, 0.05]), np.array([0.03, 0.0])
    ref = ComReference(OMEGA, k_zmp=0.5, com=c0, com_vel=v0)
    for i in range(1, 401):
        meas = p if i % 2 else np.full(2, np.nan)  # no error, or no measurement
        ref.update(p, meas, DT)
    t = 400 * DT
    c = p + (c0 - p) * math.cosh(OMEGA * t) + v0 / OMEGA * math.sinh(OMEGA * t)
    v = (c0 - p) * OMEGA * math.sinh(OMEGA * t) + v0 * math.cosh(OMEGA * t)
    np.testing.assert_allclose(ref.com, c, rtol=1e-10)
    np.testing.assert_allclose(ref.com_vel, v, rtol=1e-10)


def test_com_admittance_shifts_the_lip_zmp_against_the_measured_error():
    """A measured ZMP 10 mm ahead of the command moves the reference's ZMP k * 10 mm back,
    which accelerates the COM forward (c'' = w^2 (c - p))."""
    k = 0.4
    ref = ComReference(OMEGA, k_zmp=k, com=[0.0, 0.0], com_vel=[0.0, 0.0])
    ref.update([0.0, 0.0], [0.01, 0.0], DT)
    np.testing.assert_allclose(ref.zmp, [-k * 0.01, 0.0])
    assert ref.com_vel[0] > 0.0
    assert ref.com_vel[0] == pytest.approx(k * 0.01 * OMEGA * math.sinh(OMEGA * DT), rel=1e-12)


def test_com_reference_pull_is_the_exponential_approach_to_the_measurement():
    """Pulled at rate k towards a held measurement (and no LIP motion in between), the
    gap closes as exp(-k t) exactly, in COM and velocity alike; rate 0 leaves it."""
    ref = ComReference(OMEGA, k_zmp=0.0, com=[0.02, -0.01], com_vel=[0.1, 0.0])
    meas_c, meas_v = np.array([0.0, 0.01]), np.array([0.0, 0.05])
    gap_c, gap_v = ref.com - meas_c, ref.com_vel - meas_v
    for _ in range(30):
        ref.pull(meas_c, meas_v, 50.0, DT)
    np.testing.assert_allclose(ref.com - meas_c, gap_c * math.exp(-50.0 * 30 * DT), rtol=1e-12)
    np.testing.assert_allclose(ref.com_vel - meas_v, gap_v * math.exp(-1.5), rtol=1e-12)
    before = ref.com.copy()
    ref.pull(meas_c, meas_v, 0.0, DT)
    np.testing.assert_array_equal(ref.com, before)


def test_load_share_is_the_projection_on_the_feet_segment():
    a, b = np.array([0.0, 0.0]), np.array([0.3, 0.3])
    assert load_share([0.15, 0.15], a, b) == pytest.approx(0.5)
    assert load_share([0.075, 0.075], a, b) == pytest.approx(0.25)
    assert load_share([0.3, 0.0], a, b) == pytest.approx(0.5)  # projected
    assert load_share([-1.0, -1.0], a, b) == 0.0
    assert load_share([1.0, 1.0], a, b) == 1.0
    assert load_share([0.1, 0.1], a, a) == 0.5


def test_force_difference_sign_and_magnitude_by_hand():
    """Left foot carrying 100 N, right 160 N, the command asking 3/4 of the load on the
    left: asked 195 / 65 N, error (100 - 160) - (195 - 65) = -190 N, so after one tick
    dz = k T e (1 - exp(-dt/T)) < 0: the left sole is lowered, which loads it."""
    gains = ForceDifferenceGains(gain=1e-4, leak=0.2, limit=0.02)
    fd = ForceDifference(gains)
    left, right = np.array([0.0, 0.15]), np.array([0.0, -0.15])
    zmp = np.array([0.0, 0.075])
    assert fd.asked(zmp, left, right, 260.0) == pytest.approx((195.0, 65.0))
    dz = fd.update(zmp, left, right, 100.0, 160.0, DT)
    expected = 1e-4 * 0.2 * -190.0 * (1.0 - math.exp(-DT / 0.2))
    assert dz == pytest.approx(expected, rel=1e-12)
    assert dz < 0.0
    # The loads as asked: no correction, and dz leaks back.
    for _ in range(1000):
        dz = fd.update(zmp, left, right, 195.0, 65.0, DT)
    assert dz == pytest.approx(expected * math.exp(-1000 * DT / 0.2), rel=1e-9)


def test_split_cop_keeps_the_asked_cop_as_the_load_weighted_mean():
    """Soles at (0, 0) and (0.3, 0.3): a CoP 20 mm off the segment between them, a quarter
    of the way along, is split 3/4 : 1/4 with each sole's CoP its centre moved by the
    same 20 mm offset, and the load-weighted mean of the two is the asked CoP."""
    a, b = np.array([0.0, 0.0]), np.array([0.3, 0.3])
    normal = np.array([-1.0, 1.0]) / math.sqrt(2.0)
    cop = a + 0.25 * (b - a) + 0.02 * normal
    (cop_a, share_a), (cop_b, share_b) = split_cop(cop, a, b, (0.11, 0.06), 0.01)
    assert (share_a, share_b) == pytest.approx((0.75, 0.25))
    np.testing.assert_allclose(cop_a, a + 0.02 * normal, atol=1e-15)
    np.testing.assert_allclose(cop_b, b + 0.02 * normal, atol=1e-15)
    np.testing.assert_allclose(share_a * cop_a + share_b * cop_b, cop, atol=1e-15)


def test_split_cop_keeps_each_sole_cop_inside_its_sole():
    """A CoP 0.2 m beside both soles: each sole's share is clamped to its rectangle
    shrunk by the margin (half sizes 0.11 x 0.06 m, margin 0.01 m); a CoP beyond the
    front sole loads it alone."""
    a, b = np.array([0.0, 0.15]), np.array([0.0, -0.15])
    (cop_a, _), (cop_b, _) = split_cop([0.2, 0.0], a, b, (0.11, 0.06), 0.01)
    np.testing.assert_allclose(cop_a, [0.10, 0.15])
    np.testing.assert_allclose(cop_b, [0.10, -0.15])
    (_, share_a), (cop_b, share_b) = split_cop([0.0, -0.3], a, b, (0.11, 0.06), 0.01)
    assert (share_a, share_b) == (0.0, 1.0)
    np.testing.assert_allclose(cop_b, [0.0, -0.2])


def _foot_statics(cop, sole, force):
    """The ankle torques (pitch about +y, roll about +x) that hold a foot standing level
    with its ankle straight above the sole centre, by hand from the MJCF: the ground force
    ``force`` at ``cop`` (ankle 0.08 m above the sole) and the foot's own weight (0.972 kg
    at 0.0782 m ahead of the ankle)."""
    dx, dy = cop[0] - sole[0], cop[1] - sole[1]
    fx, fy, fz = force
    h, weight, ahead = 0.08, 0.972 * 9.81, 0.0782
    pitch = dx * fz + h * fx - weight * ahead  # toe pressed down for a CoP ahead
    roll = -dy * fz - h * fy  # the left edge pressed down for a CoP to the left
    return np.array([pitch, roll])


def test_ankle_torques_are_the_foot_statics_by_hand(robot):
    """At the stand pose (soles level, ankles above the sole centres): the torques that
    put a sole's CoP at a point are the moments of the ground force about the ankle axes
    plus the foot's weight, computed by hand (both sides, several CoPs and forces)."""
    import pinocchio as pin

    q = np.array(robot.q_stand)
    data = robot.pin_model.createData()
    pin.framesForwardKinematics(robot.pin_model, data, q)
    ankles = AnkleTorques(robot)
    for side in ("left", "right"):
        sole = data.oMf[robot.sole_frame_ids[side]].translation
        for offset, force in (
            ((0.0, 0.0), (0.0, 0.0, 0.0)),
            ((0.03, 0.0), (0.0, 0.0, 260.0)),
            ((-0.05, 0.02), (15.0, -8.0, 180.0)),
        ):
            cop = sole[:2] + np.array(offset)
            tau = ankles.torques(q, {side: (cop, np.array(force))})[side]
            np.testing.assert_allclose(tau, _foot_statics(cop, sole, force), atol=1e-3)


def test_ankle_torques_agree_with_mujoco_in_a_bent_pose(robot):
    """In a pose with every joint bent: Pinocchio's ankle torques equal MuJoCo's gravity
    force on the ankle dofs minus the ankle columns of MuJoCo's sole-site Jacobian times
    the same ground wrench (an independent model of the same MJCF)."""
    import mujoco

    from biped_dcm.robot.model import load_mujoco

    q = np.array(robot.q_stand)
    q[7:] += 0.1 * np.sin(np.arange(1, 13))
    m, d = load_mujoco(scene=True)
    d.qpos[:] = robot.q_pin_to_mj(q)
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    ankles = AnkleTorques(robot)
    for side in ("left", "right"):
        site = m.site(f"{side}_sole").id
        o = d.site_xpos[site]
        cop, force = o[:2] + np.array([0.04, -0.015]), np.array([12.0, 5.0, 240.0])
        tau = ankles.torques(q, {side: (cop, force)})[side]
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, site)
        moment = np.cross(np.array([cop[0] - o[0], cop[1] - o[1], 0.0]), force)
        generalised = d.qfrc_bias - jp.T @ force - jr.T @ moment
        dofs = [m.jnt_dofadr[m.joint(f"{side}_ankle_{n}").id] for n in ("pitch", "roll")]
        np.testing.assert_allclose(tau, generalised[dofs], rtol=1e-6, atol=1e-6)


def test_position_joint_level_walks_the_section4_gait(tmp_path):
    """End to end on the robot, ``joint_level = "position"`` (the section-4 walk under the
    end-of-step controller, scenarios/walk_section4_end_of_step_position.toml): it walks
    and meets the position level's acceptance (DCM error RMS <= 15 mm, ZMP-CoP RMS <= 20
    mm, touch-down error <= 15 mm; the scenario's [expect]), every step ends with the true
    DCM within 5 mm of the plan (measured: at most 1.0 mm), the results carry the
    resolved ``[robot]`` table and the servos stay inside their force range."""
    import json

    from biped_dcm.cli import main

    out = tmp_path / "out"
    path = ROOT / "scenarios" / "walk_section4_end_of_step_position.toml"
    assert main(["run", str(path), "--out", str(out), "--no-rrd", "--quiet"]) == 0
    r = json.loads((out / "walk_section4_end_of_step_position.json").read_text())
    assert r["robot"]["joint_level"] == "position"
    assert not r["fell"] and r["passed"], r["failures"]
    m = r["metrics"]
    assert m["dcm_error_rms"] <= 0.015 and m["zmp_cop_rms"] <= 0.020
    assert m["touchdown_error_max"] <= 0.015
    errors = [s["dcm_end_error"] for s in r["steps"]]
    assert len(errors) == 5 and all(e is not None and e < 0.005 for e in errors), errors
    assert m["torque_limit_ratio_max"] <= 1.0 + 1e-9


def test_results_robot_object_is_the_resolved_robot_table_and_null_on_the_point_mass(tmp_path):
    """``robot`` in the results: null on the point mass; on the robot the resolved
    ``[robot]`` table, ``joint_level`` defaulting to ``"torque"``."""
    import dataclasses
    import json

    from biped_dcm.cli import main
    from biped_dcm.scenario import load_scenario

    out = tmp_path / "out"
    path = ROOT / "scenarios" / "paper_fig5_open_loop.toml"
    assert main(["run", str(path), "--out", str(out), "--no-rrd", "--quiet"]) == 0
    assert json.loads((out / "paper_fig5_open_loop.json").read_text())["robot"] is None
    robot = load_scenario(ROOT / "scenarios" / "walk_section4_tracking.toml").robot
    assert robot.joint_level == "torque"
    assert set(dataclasses.asdict(robot)) >= {"joint_level", "kp", "kd", "stance_width"}
