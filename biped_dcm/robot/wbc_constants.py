"""What the whole-body QP is told once: its gains and weights (:class:`WbcGains`), and the
record of constants its kernels read (:func:`biped_dcm.robot.qp_kernels.constants_layout`)
filled from them, the robot model and the simulated model's limits
(:func:`fill_constants`). The QP itself, and what each weight weighs: :mod:`biped_dcm.robot.wbc`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from biped_dcm.robot.model import SIDES, RobotModel
from biped_dcm.scenario_spec import CONTACT_WEIGHT, RobotSpec

__all__ = ["WbcGains", "fill_constants", "supporting_chain"]


@dataclass(frozen=True)
class WbcGains:
    """Gains and weights of the whole-body QP.

    Attributes:
        kp: joint-space stiffness of the posture task [1/s^2] (default: the scenario
            key ``robot.kp``'s).
        kd: joint-space damping of the posture task [1/s] (``robot.kd``'s).
        base_weight: weight of the 6 floating-base rows of the posture task.
        joint_weight: weight of the 12 joint rows.
        force_weight: regularisation of the corner forces [1/N^2].
        contact_weight: w_c, weight of the stance soles' zero-acceleration task (the
            scenario key ``robot.contact_weight``'s default without step adjustment).
        contact_damping: k_c, sole velocity feedback in that task [1/s].
        trunk_weight: weight of the trunk-upright task (world frame), roll and pitch.
        trunk_yaw_weight: its weight about the world vertical: low, so that the trunk
            turns a little rather than the swing sole giving way when a fast swing's yaw
            moment meets the stance sole's friction bound (docs/stepping.md).
        swing_weight: weight of the swing-sole task (world frame), but its height.
        swing_height_weight: the weight of the swing sole's height (world z).
        swing_joint_weight: posture weight of the swing leg's joints while it swings.
        task_kp, task_kd: PD gains of those two tasks [1/s^2], [1/s].
        friction_safety: the fraction of the model's friction pyramid the QP may use
            (``mu_p = friction_safety * JointLevelLimits.pyramid_friction``), in (0, 1].
        momentum_weight: weight of the centroidal angular momentum rate task (0: none;
            the CMP strategy's is :data:`biped_dcm.robot.wbc.CMP_WEIGHT`), on dL/dt in N m.
    """

    kp: float = RobotSpec.kp
    kd: float = RobotSpec.kd
    base_weight: float = 1.0
    joint_weight: float = 1.0
    force_weight: float = 1e-5
    contact_weight: float = CONTACT_WEIGHT
    trunk_weight: float = 10.0
    trunk_yaw_weight: float = 0.1
    swing_weight: float = 100.0
    swing_height_weight: float = 1000.0
    swing_joint_weight: float = 0.1
    task_kp: float = 400.0
    task_kd: float = 40.0
    contact_damping: float = 20.0
    friction_safety: float = 0.7
    momentum_weight: float = 0.0


def supporting_chain(model, joint: int) -> np.ndarray:
    """(nv,) int64: 1 on the velocity columns of ``joint``'s supporting chain in the
    Pinocchio ``model`` (the joint, its parents and the floating base)."""
    mask = np.zeros(model.nv, dtype=np.int64)
    for i in model.supports[joint]:
        jm = model.joints[i]
        if jm.idx_v >= 0:
            mask[jm.idx_v : jm.idx_v + jm.nv] = 1
    return mask


def fill_constants(
    c,
    robot: RobotModel,
    g: WbcGains,
    torque_min: np.ndarray,
    torque_max: np.ndarray,
    corners_in_sole: np.ndarray,
    *,
    mu: float,
    h_force: float,
    cop_margin: float,
    momentum_weight: float,
    dt: float,
    ldot_filter: float,
    lip_exact: bool,
) -> None:
    """Fill the constants record ``c`` (a view of
    :func:`~biped_dcm.robot.qp_kernels.constants_layout`'s record) and zero the dL/dt
    filter's state in it.

    Args:
        c: the record's view (fields by name).
        robot: the Pinocchio model and its maps.
        g: the gains and weights.
        torque_min, torque_max: the motor torque range (12,) [N m], Pinocchio joint order.
        corners_in_sole: (4, 3) the sole corners in the sole frame [m].
        mu: the friction pyramid's coefficient the QP uses.
        h_force: the force block of the Hessian, in the QP's units.
        cop_margin: [m] how far inside the stance corners' hull the solved CoP keeps.
        momentum_weight: the angular momentum task's weight to start with.
        dt: control period [s]. ldot_filter: the dL/dt filter's time constant [s] (0: none).
        lip_exact: shift the CoP by the multibody offset.
    """
    model = robot.pin_model
    nv = model.nv
    c.kp[...], c.kd[...] = g.kp, g.kd
    c.task_kp[...], c.task_kd[...] = g.task_kp, g.task_kd
    c.contact_damping[...] = g.contact_damping
    c.trunk_weight[...], c.swing_weight[...] = g.trunk_weight, g.swing_weight
    c.swing_height_weight[...] = g.swing_height_weight
    c.trunk_yaw_weight[...] = g.trunk_yaw_weight
    c.momentum_weight[...] = momentum_weight
    c.ldot_wanted[:] = 0.0
    c.contact_weight[...] = g.contact_weight
    c.force_weight[...], c.mu[...] = h_force, mu
    c.cop_margin[...] = cop_margin
    # The first-order low-pass d(ldot_f)/dt = (ldot - ldot_f) / ldot_filter, discretised
    # exactly for an input held over each tick: its step response at the ticks is
    # 1 - exp(-t / ldot_filter) whatever dt (a forward or backward Euler step would
    # make the filter's time constant depend on the tick, ldot_filter + dt).
    c.ldot_alpha[...] = -math.expm1(-dt / ldot_filter) if ldot_filter > 0.0 else 1.0
    c.torque_min[:] = torque_min
    c.torque_max[:] = torque_max
    weight = robot.total_mass * 9.81
    c.half_weight[...] = 0.5 * weight
    c.fz[...] = weight  # until a first solve
    c.lip_exact[...] = 1 if lip_exact else 0
    w = np.full(nv, g.joint_weight)
    w[:6] = g.base_weight
    c.posture_weights[0] = w
    for k, side in enumerate(SIDES):
        # while this side swings its joints' posture only regularises (the swing task
        # leads; the setpoint is off whenever the trunk is not exactly upright)
        ws = w.copy()
        for j in robot.LEG_JOINTS[side]:
            ws[model.joints[model.getJointId(j)].idx_v] = g.swing_joint_weight
        c.posture_weights[1 + k] = ws
        frame = model.frames[robot.sole_frame_ids[side]]
        c.sole_in_joint[k] = frame.placement.translation
        c.chains[k] = supporting_chain(model, frame.parentJoint)
    c.chains[2] = supporting_chain(model, 1)  # the base joint
    c.damping[:] = np.asarray(model.damping)[6:]
    c.corners_in_sole[:] = corners_in_sole
    c.mj_from_pin[:] = np.asarray(robot.pin_idx_v) - 6
