"""Compiled kernel of the kinematic-inertial state estimator: all but the Pinocchio pass.

:class:`~biped_dcm.sensing.estimator.KinematicInertialEstimator` runs, per tick, one
Pinocchio pass in Python (``centerOfMass`` with velocities at the encoders' joint angles,
the base at the origin); :func:`estimate` reads Pinocchio's own output arrays (the ankle
joints' placements and velocities, the COM and its velocity: views that Pinocchio rewrites
in place) and the tick's sensor frame, and does the rest: the feet's ground reactions and
CoP, contact hysteresis and debouncing, the anchor, the orientation filter, the base
position and velocity, the COM, the DCM and the latency prediction. The readable
reference of the same mathematics is
:meth:`~biped_dcm.sensing.estimator.KinematicInertialEstimator.reference_update` (numpy);
the tests compare the two.

Determinism: plain loops in a fixed order, no ``fastmath``, no BLAS.
"""

from __future__ import annotations

import math
from itertools import accumulate

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.robot.layout import F64, I64, record

__all__ = ["ESTIMATOR_STATE", "OUT", "estimate", "sense", "sense_into_ring"]

#: The sensor frame's indices :func:`estimate` reads (``idx``), in this order: force L (3),
#: torque L (3), force R (3), torque R (3), gyro (3), accel (3), then the 12 joint
#: positions and the 12 joint velocities in Pinocchio's joint order.
N_SENSOR_INDEX = 42
#: The output vector ``out`` (:func:`estimate` writes it in this order): name -> slice.
#: q and v are Pinocchio's; contact holds a 0 / 1 flag per foot.
_OUT_WIDTHS = {"q": 19, "v": 18, "com": 3, "com_vel": 3, "dcm": 2, "cop": 2, "foot_fz": 2,
               "contact": 2}  # fmt: skip
_OUT_STARTS = (0, *accumulate(_OUT_WIDTHS.values()))
OUT = {
    name: slice(a, a + w)
    for (name, w), a in zip(_OUT_WIDTHS.items(), _OUT_STARTS[:-1], strict=True)
}
N_OUT = _OUT_STARTS[-1]  # 51

ESTIMATOR_STATE = record(
    # settings
    ("dt", F64),
    ("omega", F64),
    ("latency", F64),
    ("kp_kin", F64),
    ("ki_kin", F64),
    ("kp_acc", F64),
    ("ki_acc", F64),
    ("fusion", F64),
    ("contact_on", F64),
    ("contact_off", F64),
    ("debounce_on", I64),
    ("debounce_off", I64),
    ("foot_mass", F64),
    ("gravity", F64),
    ("mass", F64),
    ("cop_min_load", F64),
    ("anchor_ratio", F64),
    ("sole_offset", F64, (2, 3)),
    ("foot_com", F64, (2, 3)),
    ("floor_z", F64),
    # state
    ("quat", F64, (4,)),  # w x y z
    ("bias", F64, (3,)),
    ("vel", F64, (3,)),
    ("anchor", I64),
    ("anchor_rot", F64, (3, 3)),
    ("anchor_pos", F64, (3,)),
    ("contact", I64, (2,)),
    ("count", I64, (2,)),
    # outputs
    ("base_pos", F64, (3,)),
    ("base_vel_local", F64, (3,)),
    ("omega_b", F64, (3,)),
    ("com", F64, (3,)),
    ("com_vel", F64, (3,)),
    ("dcm", F64, (2,)),
    ("cop", F64, (2,)),
    ("fz", F64, (2,)),
    ("out", F64, (N_OUT,)),
    # scratch
    ("rot", F64, (3, 3)),
    ("rot_fw", F64, (2, 3, 3)),
    ("sole_b", F64, (2, 3)),
    ("force", F64, (2, 3)),
    ("torque", F64, (2, 3)),
)


@njit
def _quat_to_mat(q: np.ndarray, R: np.ndarray) -> None:
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit
def _level_into(R: np.ndarray, out: np.ndarray) -> None:
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    out[0, 0], out[0, 1], out[0, 2] = c, -s, 0.0
    out[1, 0], out[1, 1], out[1, 2] = s, c, 0.0
    out[2, 0], out[2, 1], out[2, 2] = 0.0, 0.0, 1.0


@njit
def _mat_vec(R, v, out) -> None:
    for i in range(3):
        out[i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]


@njit
def estimate(state, y, idx, rot_l, pos_l, rot_r, pos_r, vlin_l, vang_l, vlin_r, vang_r,
             com_b, vcom_b) -> None:  # fmt: skip
    """One tick of the estimator on the sensor frame ``y`` and the Pinocchio pass's views
    (base frame: ankle joint rotations and positions, their velocities in the joint
    frame, COM and COM velocity); writes the outputs and the new state into ``s``."""
    s = state[0]
    dt = s.dt
    R = s.rot
    _quat_to_mat(s.quat, R)
    rots = (rot_l, rot_r)
    poss = (pos_l, pos_r)
    # Feet: soles in the base frame; ground reactions.
    mg = s.foot_mass * s.gravity
    for k in range(2):
        rf, pf = rots[k], poss[k]
        for i in range(3):
            s.sole_b[k, i] = pf[i] + (rf[i, 0] * s.sole_offset[k, 0]
                                      + rf[i, 1] * s.sole_offset[k, 1]
                                      + rf[i, 2] * s.sole_offset[k, 2])  # fmt: skip
        for i in range(3):
            for j in range(3):
                s.rot_fw[k, i, j] = R[i, 0] * rf[0, j] + R[i, 1] * rf[1, j] + R[i, 2] * rf[2, j]
        g0, g1, g2 = s.rot_fw[k, 2, 0] * mg, s.rot_fw[k, 2, 1] * mg, s.rot_fw[k, 2, 2] * mg
        b = 6 * k
        f0, f1, f2 = g0 - y[idx[b]], g1 - y[idx[b + 1]], g2 - y[idx[b + 2]]
        c0, c1, c2 = s.foot_com[k, 0], s.foot_com[k, 1], s.foot_com[k, 2]
        s.force[k, 0], s.force[k, 1], s.force[k, 2] = f0, f1, f2
        s.torque[k, 0] = (c1 * g2 - c2 * g1) - y[idx[b + 3]]
        s.torque[k, 1] = (c2 * g0 - c0 * g2) - y[idx[b + 4]]
        s.torque[k, 2] = (c0 * g1 - c1 * g0) - y[idx[b + 5]]
        s.fz[k] = s.rot_fw[k, 2, 0] * f0 + s.rot_fw[k, 2, 1] * f1 + s.rot_fw[k, 2, 2] * f2
    # Contacts: hysteresis and debouncing.
    for k in range(2):
        if s.contact[k] != 0:
            s.count[k] = s.count[k] + 1 if s.fz[k] < s.contact_off else 0
            if s.count[k] >= s.debounce_off:
                s.contact[k] = 0
                s.count[k] = 0
        else:
            s.count[k] = s.count[k] + 1 if s.fz[k] > s.contact_on else 0
            if s.count[k] >= s.debounce_on:
                s.contact[k] = 1
                s.count[k] = 0
    # Anchor.
    a = s.anchor
    o = 1 - a
    if s.contact[o] != 0 and (s.fz[o] > s.anchor_ratio * s.fz[a] or s.contact[a] == 0):
        for i in range(3):
            lever_a = R[i, 0] * s.sole_b[a, 0] + R[i, 1] * s.sole_b[a, 1] + R[i, 2] * s.sole_b[a, 2]
            lever_o = R[i, 0] * s.sole_b[o, 0] + R[i, 1] * s.sole_b[o, 1] + R[i, 2] * s.sole_b[o, 2]
            s.anchor_pos[i] = s.anchor_pos[i] - lever_a + lever_o
        s.anchor_pos[2] = s.floor_z
        _level_into(s.rot_fw[o], s.anchor_rot)
        s.anchor = o
        a = o
    # Orientation filter (Mahony-type), body frame.
    w0 = y[idx[12]] - s.bias[0]
    w1 = y[idx[13]] - s.bias[1]
    w2 = y[idx[14]] - s.bias[2]
    e0 = e1 = e2 = 0.0
    kp = 0.0
    if s.contact[a] != 0:
        # M = R^T R_kin, R_kin = anchor_rot rf^T; error = vee of M's skew part.
        rf = rots[a]
        M = np.empty((3, 3))
        K = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                K[i, j] = (s.anchor_rot[i, 0] * rf[j, 0] + s.anchor_rot[i, 1] * rf[j, 1]
                           + s.anchor_rot[i, 2] * rf[j, 2])  # fmt: skip
        for i in range(3):
            for j in range(3):
                M[i, j] = R[0, i] * K[0, j] + R[1, i] * K[1, j] + R[2, i] * K[2, j]
        e0 = 0.5 * (M[2, 1] - M[1, 2])
        e1 = 0.5 * (M[0, 2] - M[2, 0])
        e2 = 0.5 * (M[1, 0] - M[0, 1])
        kp, ki = s.kp_kin, s.ki_kin
    else:
        a0, a1, a2 = y[idx[15]], y[idx[16]], y[idx[17]]
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        ki = 0.0
        if norm > 1e-6:
            a0, a1, a2 = a0 / norm, a1 / norm, a2 / norm
            r0, r1, r2 = R[2, 0], R[2, 1], R[2, 2]
            e0, e1, e2 = a1 * r2 - a2 * r1, a2 * r0 - a0 * r2, a0 * r1 - a1 * r0
            kp, ki = s.kp_acc, s.ki_acc
    s.bias[0] -= ki * e0 * dt
    s.bias[1] -= ki * e1 * dt
    s.bias[2] -= ki * e2 * dt
    # Integrate q <- q (x) exp((w + kp e) dt / 2), as mju_quatIntegrate.
    u0, u1, u2 = w0 + kp * e0, w1 + kp * e1, w2 + kp * e2
    norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    q = s.quat
    if norm > 0.0:
        half = 0.5 * norm * dt
        sh = math.sin(half) / norm
        d0, d1, d2, d3 = math.cos(half), u0 * sh, u1 * sh, u2 * sh
        qw, qx, qy, qz = q[0], q[1], q[2], q[3]
        q[0] = qw * d0 - qx * d1 - qy * d2 - qz * d3
        q[1] = qw * d1 + qx * d0 + qy * d3 - qz * d2
        q[2] = qw * d2 - qx * d3 + qy * d0 + qz * d1
        q[3] = qw * d3 + qx * d2 - qy * d1 + qz * d0
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= n
    _quat_to_mat(q, R)
    s.omega_b[0], s.omega_b[1], s.omega_b[2] = w0, w1, w2
    ow = np.empty(3)
    _mat_vec(R, s.omega_b, ow)
    # Base position and velocity from the anchor leg, fused with the accelerometer.
    lever = np.empty(3)
    _mat_vec(R, s.sole_b[a], lever)
    for i in range(3):
        s.base_pos[i] = s.anchor_pos[i] - lever[i]
    rf = rots[a]
    vl = vlin_l if a == 0 else vlin_r
    va = vang_l if a == 0 else vang_r
    off = np.empty(3)
    _mat_vec(rf, s.sole_offset[a], off)
    wa = np.empty(3)
    _mat_vec(rf, va, wa)
    vs = np.empty(3)
    _mat_vec(rf, vl, vs)
    vs[0] += wa[1] * off[2] - wa[2] * off[1]
    vs[1] += wa[2] * off[0] - wa[0] * off[2]
    vs[2] += wa[0] * off[1] - wa[1] * off[0]
    rvs = np.empty(3)
    _mat_vec(R, vs, rvs)
    acc = np.empty(3)
    acc_b = np.empty(3)
    acc_b[0], acc_b[1], acc_b[2] = y[idx[15]], y[idx[16]], y[idx[17]]
    _mat_vec(R, acc_b, acc)
    acc[2] -= s.gravity
    cx = ow[1] * lever[2] - ow[2] * lever[1]
    cy = ow[2] * lever[0] - ow[0] * lever[2]
    cz = ow[0] * lever[1] - ow[1] * lever[0]
    v_kin = (-(cx + rvs[0]), -(cy + rvs[1]), -(cz + rvs[2]))
    al = s.fusion
    for i in range(3):
        s.vel[i] = al * (s.vel[i] + acc[i] * dt) + (1.0 - al) * v_kin[i]
    for i in range(3):
        s.base_vel_local[i] = R[0, i] * s.vel[0] + R[1, i] * s.vel[1] + R[2, i] * s.vel[2]
    # CoP of the loaded soles, and the ground force on them (world).
    num0 = num1 = 0.0
    loaded = 0.0
    gx = gy = gz = 0.0
    for k in range(2):
        f0, f1, f2 = s.force[k, 0], s.force[k, 1], s.force[k, 2]
        if f2 > 1.0 and s.fz[k] > s.cop_min_load:
            loaded += s.fz[k]
            rw = s.rot_fw[k]
            gx += rw[0, 0] * f0 + rw[0, 1] * f1 + rw[0, 2] * f2
            gy += rw[1, 0] * f0 + rw[1, 1] * f1 + rw[1, 2] * f2
            gz += rw[2, 0] * f0 + rw[2, 1] * f1 + rw[2, 2] * f2
            h = -s.sole_offset[k, 2]
            lx = -(s.torque[k, 1] + h * f0) / f2
            ly = (s.torque[k, 0] - h * f1) / f2
            lz = -h
            rfk, pfk = rots[k], poss[k]
            pb = np.empty(3)
            for i in range(3):
                pb[i] = pfk[i] + rfk[i, 0] * lx + rfk[i, 1] * ly + rfk[i, 2] * lz
            px = s.base_pos[0] + R[0, 0] * pb[0] + R[0, 1] * pb[1] + R[0, 2] * pb[2]
            py = s.base_pos[1] + R[1, 0] * pb[0] + R[1, 1] * pb[1] + R[1, 2] * pb[2]
            num0 += s.fz[k] * px
            num1 += s.fz[k] * py
    if loaded > 1.0:
        s.cop[0], s.cop[1] = num0 / loaded, num1 / loaded
    else:
        s.cop[0], s.cop[1] = math.nan, math.nan
    # COM, COM velocity, DCM, latency prediction (Newton with the sensed ground force).
    arm = np.empty(3)
    _mat_vec(R, com_b, arm)
    rvc = np.empty(3)
    _mat_vec(R, vcom_b, rvc)
    s.com_vel[0] = s.vel[0] + (ow[1] * arm[2] - ow[2] * arm[1]) + rvc[0]
    s.com_vel[1] = s.vel[1] + (ow[2] * arm[0] - ow[0] * arm[2]) + rvc[1]
    s.com_vel[2] = s.vel[2] + (ow[0] * arm[1] - ow[1] * arm[0]) + rvc[2]
    for i in range(3):
        s.com[i] = s.base_pos[i] + arm[i]
    d = s.latency
    if d > 0.0:
        acc_c = (gx / s.mass, gy / s.mass, gz / s.mass - s.gravity)
        for i in range(3):
            s.com[i] = (s.com[i] + s.com_vel[i] * d) + (0.5 * d * d) * acc_c[i]
            s.com_vel[i] = s.com_vel[i] + acc_c[i] * d
    s.dcm[0] = s.com[0] + s.com_vel[0] / s.omega
    s.dcm[1] = s.com[1] + s.com_vel[1] / s.omega
    # The output vector.
    out = s.out
    for i in range(3):
        out[i] = s.base_pos[i]
    out[3], out[4], out[5], out[6] = q[1], q[2], q[3], q[0]
    for i in range(12):
        out[7 + i] = y[idx[18 + i]]
        out[25 + i] = y[idx[30 + i]]
    for i in range(3):
        out[19 + i] = s.base_vel_local[i]
        out[22 + i] = s.omega_b[i]
        out[37 + i] = s.com[i]
        out[40 + i] = s.com_vel[i]
    out[43], out[44] = s.dcm[0], s.dcm[1]
    out[45], out[46] = s.cop[0], s.cop[1]
    out[47], out[48] = s.fz[0], s.fz[1]
    out[49], out[50] = float(s.contact[0]), float(s.contact[1])


@njit
def sense(sensordata, noise, sigma, bias, quantum, joint_pos, quat, out) -> None:
    """``out = sensordata + bias + sigma * noise``, the joint positions ``joint_pos``
    rounded to ``quantum`` (if > 0), the quaternion at ``quat`` normalised: one tick of
    :class:`~biped_dcm.sensing.sensors.SensorModel` (``noise``: standard normal draws)."""
    for i in range(out.shape[0]):
        out[i] = (sigma[i] * noise[i] + sensordata[i]) + bias[i]
    if quantum > 0.0:
        for k in range(joint_pos.shape[0]):
            i = joint_pos[k]
            out[i] = np.round(out[i] / quantum) * quantum
    n = 0.0
    for k in range(4):
        n += out[quat[k]] * out[quat[k]]
    n = math.sqrt(n)
    for k in range(4):
        out[quat[k]] /= n


@njit
def sense_into_ring(sensordata, noise, sigma, bias, quantum, joint_pos, quat, ring, count):
    """:func:`sense` into row ``count % len(ring)`` of the latency ring ``ring``
    ``(delay + 1, n)``; returns the row the controller reads now: the one written
    ``delay`` ticks ago, or row 0 (the first reading) while there is none that old."""
    n = ring.shape[0]
    slot = count % n
    sense(sensordata, noise, sigma, bias, quantum, joint_pos, quat, ring[slot])
    if count + 1 <= n - 1:
        return 0
    return (slot + 1) % n
