"""The position joint level's stabiliser, piece by piece against closed forms and hand
computations (biped_dcm/robot/stabilizer.py), and the position joint level on the robot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from biped_dcm.robot.stabilizer import (
    AnkleAdmittance,
    AnkleGains,
    ComReference,
    ForceDifference,
    ForceDifferenceGains,
    LeakyAdmittance,
    load_share,
    tilt,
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


def test_ankle_admittance_turns_the_sole_towards_the_asked_cop():
    """CoP 10 mm behind and 5 mm left of the asked one: pitch > 0 (toe down, pressing the
    front) and roll > 0 (right edge down), k T (1 - exp(-dt/T)) times the errors after a
    tick; checked on the rotation itself: the sole's side towards the asked CoP goes down."""
    ank = AnkleAdmittance(AnkleGains(gain=2.0, leak=0.3, limit=0.05))
    asked, measured = np.array([0.01, 0.0]), np.array([0.0, 0.005])
    roll, pitch = ank.update(asked, measured, DT).tolist()
    scale = 2.0 * 0.3 * (1.0 - math.exp(-DT / 0.3))
    assert pitch == pytest.approx(scale * 0.01, rel=1e-12)
    assert roll == pytest.approx(scale * 0.005, rel=1e-12)
    r = tilt(roll, pitch)
    towards = np.array([*(asked - measured), 0.0])  # the direction the CoP must go
    assert (r @ towards)[2] < 0.0  # that side of the sole is turned down
    assert np.allclose(ank.update(asked, [np.nan, np.nan], DT), ank.law.x)


def test_tilt_is_a_rotation():
    r = tilt(0.03, -0.02)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_position_joint_level_walks_the_steps_and_its_fall_is_detected(tmp_path):
    """End to end on the robot, ``joint_level = "position"`` (the section-4 walk under the
    end-of-step controller): the results carry the resolved ``[robot]`` table, each of the
    first four steps ends with the true DCM within 15 mm of the plan, the servos stay
    inside their force range, and the fall in the last step (the known limit, README) is
    detected and explained physically."""
    import json

    from biped_dcm.cli import main

    out = tmp_path / "out"
    path = ROOT / "scenarios" / "walk_section4_end_of_step_position.toml"
    assert main(["run", str(path), "--out", str(out), "--no-rrd", "--quiet"]) == 0
    r = json.loads((out / "walk_section4_end_of_step_position.json").read_text())
    assert r["robot"]["joint_level"] == "position"
    errors = [s["dcm_end_error"] for s in r["steps"][:4]]
    assert all(e is not None and e < 0.015 for e in errors), errors
    assert r["metrics"]["torque_limit_ratio_max"] <= 1.0 + 1e-9
    assert r["fell"] and r["fall_time"] > 4.0 and r["fall_cause"] == "sole_tipping"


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
