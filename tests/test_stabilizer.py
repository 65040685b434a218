"""The position joint level's stabiliser, piece by piece against closed forms, hand
computations and MuJoCo (biped_dcm/robot/stabilizer.py, the ankle torques of
biped_dcm/robot/reference_dynamics.py), and the position joint level on the robot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from biped_dcm.robot.reference_dynamics import AnkleTorques, SmoothSetpoint
from biped_dcm.robot.stabilizer import (
    ComReference,
    CriticallyDamped,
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


def test_critically_damped_step_response_is_the_closed_form():
    """From rest at 0 towards a held input u: x(t) = u (1 - (1 + w t) exp(-w t)) and
    x'(t) = u w^2 t exp(-w t), at every tick to rounding; the acceleration returned is
    the tick's mean, (x'(t) - x'(t - dt)) / dt."""
    w, u = 80.0, 0.3
    law = CriticallyDamped(w)
    e, v = np.array([-u]), np.zeros(1)
    for i in range(1, 201):
        v_before = v.copy()
        e, v, a = law.step(e, v, DT)
        t = i * DT
        assert u + e[0] == pytest.approx(u * (1.0 - (1.0 + w * t) * math.exp(-w * t)), rel=1e-12)
        assert v[0] == pytest.approx(u * w * w * t * math.exp(-w * t), rel=1e-12)
        assert a[0] == pytest.approx((v[0] - v_before[0]) / DT, rel=1e-12)


def test_critically_damped_against_fine_integration_of_the_ode():
    """x'' = w^2 (u - x) - 2 w x' with u a sinusoid held over each tick (the setpoint's
    staircase): the exact step agrees with a fine Runge-Kutta integration, position and
    velocity, and the mean accelerations with the fine integration's velocity changes."""
    w = 100.0
    law = CriticallyDamped(w)
    x = np.zeros(2)
    xd = np.zeros(2)
    e, v = np.zeros(2), np.zeros(2)
    u_prev = np.zeros(2)
    sub = 100
    h = DT / sub

    def rate(x, xd, u):
        return xd, w * w * (u - x) - 2.0 * w * xd

    for i in range(300):
        u = np.array([math.sin(9.0 * i * DT), 0.2 * math.cos(4.0 * i * DT)])
        e = e + (u_prev - u)  # the filter's state x - u, re-based on the new input
        xd_start = xd.copy()
        for _ in range(sub):  # classical RK4
            k1 = rate(x, xd, u)
            k2 = rate(x + 0.5 * h * k1[0], xd + 0.5 * h * k1[1], u)
            k3 = rate(x + 0.5 * h * k2[0], xd + 0.5 * h * k2[1], u)
            k4 = rate(x + h * k3[0], xd + h * k3[1], u)
            x = x + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            xd = xd + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        e, v, a = law.step(e, v, DT)
        np.testing.assert_allclose(u + e, x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(v, xd, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(a, (xd - xd_start) / DT, rtol=1e-7, atol=1e-7)
        u_prev = u


def test_critically_damped_acceleration_is_the_input_s_delayed_by_two_over_w():
    """A slow sinusoid through the filter: its acceleration is the input's acceleration
    delayed by the filter's group delay 2 / w, within 2 % of the amplitude (the
    staircase of a 1 kHz input adds no ripple to the tick's mean acceleration)."""
    w, f = 100.0, 1.5
    k = 2.0 * math.pi * f
    law = CriticallyDamped(w)
    e, v = np.zeros(1), np.zeros(1)
    x = 0.0
    worst = 0.0
    for i in range(1500):
        u = math.sin(k * i * DT)
        e = np.array([x - u])
        e, v, a = law.step(e, v, DT)
        x = u + e[0]
        if i > 300:  # the start's transient gone
            delayed = -k * k * math.sin(k * (i * DT - 2.0 / w))
            worst = max(worst, abs(a[0] - delayed))
    assert worst < 0.02 * k * k, worst


def test_critically_damped_omega_must_be_positive():
    with pytest.raises(ValueError, match="omega"):
        CriticallyDamped(0.0)


def _hip_motion(robot, t):
    """A standing pose whose left hip pitch and base pitch swing (Pinocchio q)."""
    import pinocchio as pin

    m = robot.pin_model
    q = pin.neutral(m)
    q[2] = 0.8
    q[robot.pin_idx_q[robot.joint_names.index("left_hip_pitch")]] += 0.3 * math.sin(9.4 * t)
    rot = pin.rpy.rpyToMatrix(0.0, 0.1 * math.sin(3.0 * t), 0.0)
    q[3:7] = pin.Quaternion(rot).coeffs()
    return q


def test_smooth_setpoint_offset_is_the_filtered_motion_s_angular_momentum_rate(robot):
    """The offset of SmoothSetpoint is (e_z x dL/dt) / (m g) of its filtered motion:
    checked against a central difference of L(q_f, v_f) (Pinocchio's centroidal momentum
    of the filter's own configuration and velocity) over the ticks either side, and, the
    start's transient gone, against the input motion's exact dL/dt delayed by 2 / w
    (a central difference along the analytic trajectory), within 5 % of its range. A
    setpoint at rest gives no offset."""
    import pinocchio as pin

    m = robot.pin_model
    d = m.createData()
    weight = sum(i.mass for i in m.inertias) * 9.81
    w = 100.0
    sm = SmoothSetpoint(robot, w)

    def momentum(q, v):
        return np.array(pin.computeCentroidalMomentum(m, d, q, v).angular)

    def true_rate(t, h=1e-5):
        def lm(s):
            vel = pin.difference(m, _hip_motion(robot, s - 1e-6), _hip_motion(robot, s + 1e-6))
            return momentum(_hip_motion(robot, s), vel / 2e-6)

        return (lm(t + h) - lm(t - h)) / (2.0 * h)

    states, offsets = [], []
    for i in range(700):
        offsets.append(sm.update(_hip_motion(robot, i * DT), DT).copy())
        states.append((sm.q.copy(), sm.v.copy()))
    worst_own, worst_delayed, span = 0.0, 0.0, 0.0
    for i in range(300, 699):
        dl = (momentum(*states[i + 1]) - momentum(*states[i - 1])) / (2.0 * DT)
        own = np.array([-dl[1], dl[0]]) / weight
        rate = true_rate(i * DT - 2.0 / w)
        delayed = np.array([-rate[1], rate[0]]) / weight
        worst_own = max(worst_own, float(np.abs(offsets[i] - own).max()))
        worst_delayed = max(worst_delayed, float(np.abs(offsets[i] - delayed).max()))
        span = max(span, float(np.abs(delayed).max()))
    assert span > 0.05  # the motion asks for a real offset (~0.15 m)
    assert worst_own < 0.01 * span, (worst_own, span)
    assert worst_delayed < 0.05 * span, (worst_delayed, span)
    still = SmoothSetpoint(robot, w)
    q = _hip_motion(robot, 0.3)
    for _ in range(50):
        off = still.update(q, DT)
    np.testing.assert_allclose(off, 0.0, atol=1e-12)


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
    end-of-step controller, scenarios/walk_section4_end_of_step_position.toml), closed on
    the default kinematic-inertial estimate: it walks and meets the position level's
    acceptance (DCM error RMS <= 15 mm, ZMP-CoP RMS <= 20 mm, touch-down error <= 15 mm;
    the scenario's [expect]), every step ends with the true DCM within 10 mm of the plan
    (measured: at most 4.4 mm; on MuJoCo's state it was 1.0 mm), the results carry the
    resolved ``[robot]`` table, the estimator is the default one and the servos stay
    inside their force range."""
    import json

    from biped_dcm.cli import main

    out = tmp_path / "out"
    path = ROOT / "scenarios" / "walk_section4_end_of_step_position.toml"
    assert main(["run", str(path), "--out", str(out), "--no-rrd", "--quiet"]) == 0
    r = json.loads((out / "walk_section4_end_of_step_position.json").read_text())
    assert r["robot"]["joint_level"] == "position"
    assert r["sensing"]["estimator"] == "kinematic_inertial"
    assert not r["fell"] and r["passed"], r["failures"]
    m = r["metrics"]
    assert m["dcm_error_rms"] <= 0.015 and m["zmp_cop_rms"] <= 0.020
    assert m["touchdown_error_max"] <= 0.015
    errors = [s["dcm_end_error"] for s in r["steps"]]
    assert len(errors) == 5 and all(e is not None and e < 0.010 for e in errors), errors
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


def test_smooth_setpoint_keeps_its_error_over_a_flagged_jump(robot):
    """A setpoint re-framed at tick 200 (the base shifted by millimetres, a hip by 10
    mrad, as an IK re-solve at a contact switch does): on a pose at rest, flagged as a
    jump, the offset stays zero and the filtered pose moves with the jump; not flagged,
    the filter follows the jump and the offset spikes (over 0.1 m). On the moving
    setpoint, flagged, the offsets stay within 1/20 of that spike of the unshifted
    motion's (the flagged tick's own motion is the only thing lost)."""
    shift = np.zeros(robot.pin_model.nq)
    shift[:3] = (0.005, -0.003, 0.0)
    shift[robot.pin_idx_q[robot.joint_names.index("right_hip_pitch")]] = 0.01

    def run(motion, mode):
        sm = SmoothSetpoint(robot, 100.0)
        out = []
        for i in range(260):
            q = motion(i * DT)
            if mode != "none" and i >= 200:
                q += shift
            out.append(sm.update(q, DT, jump=(mode == "flagged" and i == 200)).copy())
        return np.array(out), sm

    def still(t):
        return _hip_motion(robot, 0.1)

    rest, sm = run(still, "flagged")
    np.testing.assert_allclose(rest, 0.0, atol=1e-12)
    np.testing.assert_allclose(sm.q, still(0.0) + shift, atol=1e-12)
    spike = np.abs(run(still, "unflagged")[0]).max()
    assert spike > 0.1
    moving = {mode: run(lambda t: _hip_motion(robot, t), mode)[0] for mode in ("none", "flagged")}
    assert np.abs(moving["flagged"] - moving["none"]).max() < 0.05 * spike


def test_position_level_stance_ankle_servos_deliver_the_asked_torques(tmp_path):
    """The ankle torque control through MuJoCo's servos: on MuJoCo's state (the estimate
    is the truth at the tick's start, no latency), in the weight shift's last tick (both
    soles) and the run's first (the right sole alone), each stance ankle's actuator
    force over the step (MuJoCo's own PD law, ``kp (ctrl - q) - kv q'``) is the torque
    the level asked of it; on the kinematic-inertial estimate the angle is carried over
    the sensors' latency."""
    import dataclasses

    from biped_dcm.backends.mujoco import MujocoBackend, reading_age
    from biped_dcm.backends.mujoco_phase import DOUBLE_SUPPORT
    from biped_dcm.loop import build_plan
    from biped_dcm.pushes import TickPush
    from biped_dcm.scenario import load_scenario

    src = (ROOT / "scenarios" / "walk_section4_tracking_position.toml").read_text()
    path = tmp_path / "truth.toml"
    path.write_text(src + '\n[sensing]\nestimator = "ground_truth"\n')
    sc = load_scenario(path)
    assert reading_age(sc.sensing, 0.001) == 0.0
    ki = dataclasses.replace(sc.sensing, estimator="kinematic_inertial", latency=0.003)
    assert reading_age(ki, 0.001) == pytest.approx(0.003)
    backend = MujocoBackend(sc, build_plan(sc))
    level = backend.joint_level
    assert level.latency == 0.0
    asked = {}
    torques = level.ankles.torques

    def spy(q, soles):
        out = torques(q, soles)
        asked.update({side: tau.copy() for side, tau in out.items()})
        return out

    level.ankles.torques = spy
    force = backend.data.actuator_force
    limit = backend.model.actuator_forcerange[:, 1]

    def check(stance):
        assert set(asked) == set(stance)
        for side, tau in asked.items():
            i = level._ankle_act[side]
            assert np.all(np.abs(tau) < limit[i])  # not clipped by the motors
            np.testing.assert_allclose(force[i], tau, rtol=1e-9, atol=1e-9)
        assert max(float(np.abs(tau).max()) for tau in asked.values()) > 1.0  # [N m]

    # The weight shift's last tick was run by the constructor: redo one like it.
    est = backend.estimator.update(0.0, backend.sensors)
    ahead = np.array([0.03, 0.01])  # a CoP away from the ankles: torques of newton-metres
    backend._tick(est.cop[:2] + ahead, None, est, DOUBLE_SUPPORT, judged=False)
    check(("left", "right"))
    asked.clear()
    est = backend.observe()
    stance = backend.phase.current.stance
    assert stance == ("right",)
    sole = backend.phase.landed["right"].translation[:2]
    backend.advance(sole + ahead, TickPush(np.zeros(2), ()))
    check(stance)
