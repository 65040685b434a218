"""Whole-body IK (docs/design.md#whole-body-ik): limb Jacobians, eq. (39), errors, warm start."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from biped_dcm.errors import IKError, IKInputError
from biped_dcm.robot.ik import (
    IKTargets,
    LimbKinematics,
    WholeBodyIK,
    damped_solve,
    eq39_step,
)
from biped_dcm.robot.model import LEG_JOINTS, SIDES, RobotModel
from biped_dcm.swing import SwingTrajectory

EPS = 1e-6  # central-difference step
FD_TOL = 1e-8
ACCEPT_POS = 1e-4  # 0.1 mm
ACCEPT_ROT = 1e-4  # rad
OTHER = {"left": "right", "right": "left"}


@pytest.fixture(scope="module")
def ik(robot: RobotModel) -> WholeBodyIK:
    """One solver with the default settings."""
    return WholeBodyIK(robot)


@pytest.fixture(scope="module")
def tight_ik(robot: RobotModel) -> WholeBodyIK:
    """A solver converged to 1e-11, for comparisons of solutions."""
    return WholeBodyIK(robot, tolerance=1e-11, rotation_tolerance=1e-11, max_iterations=40)


# ---------------------------------------------------------------------------- helpers


def leg_idx(robot: RobotModel, side: str, which: str = "q") -> np.ndarray:
    idx = robot.pin_idx_q if which == "q" else robot.pin_idx_v
    names = list(robot.joint_names)
    return np.array([idx[names.index(j)] for j in LEG_JOINTS[side]])


def walking_posture(
    robot: RobotModel, rng: np.random.Generator, spread: float = 0.15
) -> np.ndarray:
    """Stand pose with random joint offsets (knees kept bent) and a random base pose."""
    q = robot.q_stand.copy()
    q[7:] += rng.uniform(-spread, spread, 12)
    for side in SIDES:
        knee = leg_idx(robot, side)[3]
        q[knee] = max(q[knee], 0.4)
    lo, hi = robot.pin_model.lowerPositionLimit[7:], robot.pin_model.upperPositionLimit[7:]
    q[7:] = np.clip(q[7:], lo, hi)
    q[0:3] = rng.uniform(-0.5, 0.5, 3)
    quat = pin.Quaternion(pin.exp3(rng.uniform(-0.3, 0.3, 3)))
    q[3:7] = quat.coeffs()
    return q


def targets_of(robot: RobotModel, q: np.ndarray, stance: str) -> IKTargets:
    """The IK targets that configuration ``q`` meets exactly (trunk as in ``q``)."""
    return IKTargets(
        stance=stance,
        stance_sole=robot.sole_pose(q, stance),
        com=robot.com(q),
        swing_sole=robot.sole_pose(q, OTHER[stance]),
        base_rotation=pin.XYZQUATToSE3(q[:7]).rotation.copy(),
    )


def world_residuals(robot: RobotModel, q: np.ndarray, t: IKTargets) -> np.ndarray:
    """Independent FK check: (stance position, stance rotation, trunk, COM, swing, swing rot)."""
    base = pin.XYZQUATToSE3(q[:7])
    s1 = robot.sole_pose(q, t.stance)
    s2 = robot.sole_pose(q, OTHER[t.stance])
    return np.array(
        (
            np.linalg.norm(s1.translation - t.stance_sole.translation),
            np.linalg.norm(pin.log3(t.stance_sole.rotation @ s1.rotation.T)),
            np.linalg.norm(pin.log3(t.base_rotation @ base.rotation.T)),
            np.linalg.norm(robot.com(q) - t.com),
            np.linalg.norm(s2.translation - t.swing_sole.translation),
            np.linalg.norm(pin.log3(t.swing_sole.rotation @ s2.rotation.T)),
        )
    )


def assert_reached(robot: RobotModel, q: np.ndarray, t: IKTargets) -> None:
    res = world_residuals(robot, q, t)
    assert res[0] < 1e-9, res
    assert res[1] < ACCEPT_ROT and res[2] < ACCEPT_ROT and res[5] < ACCEPT_ROT, res
    assert res[3] < ACCEPT_POS and res[4] < ACCEPT_POS, res
    lo, hi = robot.pin_model.lowerPositionLimit[7:], robot.pin_model.upperPositionLimit[7:]
    assert np.all(q[7:] >= lo) and np.all(q[7:] <= hi)


def stance_fixed_state(robot: RobotModel, q: np.ndarray, dq: np.ndarray, stance: str):
    """(stance sole pose, trunk rotation, COM, swing sole pose) after moving the joints by dq
    [limb 1, limb 2], the base following the stance leg so that the stance sole stays put."""
    qh = q.copy()
    qh[leg_idx(robot, stance)] += dq[:6]
    qh[leg_idx(robot, OTHER[stance])] += dq[6:]
    move = robot.sole_pose(q, stance) * robot.sole_pose(qh, stance).inverse()
    qh[:7] = pin.SE3ToXYZQUAT(move * pin.XYZQUATToSE3(qh[:7]))
    return (
        robot.sole_pose(qh, stance),
        pin.XYZQUATToSE3(qh[:7]).rotation.copy(),
        robot.com(qh),
        robot.sole_pose(qh, OTHER[stance]),
    )


def base_twist_to_v(q: np.ndarray, v_o: np.ndarray, w_o: np.ndarray) -> np.ndarray:
    """Pinocchio free-flyer velocity (pelvis frame) of a world base twist at the origin."""
    R = pin.XYZQUATToSE3(q[:7]).rotation
    return np.concatenate((R.T @ v_o, R.T @ w_o))


def fd_rates(robot: RobotModel, q: np.ndarray, v: np.ndarray, stance: str):
    """Central differences along ``v`` of (COM, sole 1 twist, sole 2 twist), world."""
    qp = pin.integrate(robot.pin_model, q, EPS * v)
    qm = pin.integrate(robot.pin_model, q, -EPS * v)
    com = (robot.com(qp) - robot.com(qm)) / (2 * EPS)
    twists = []
    for side in (stance, OTHER[stance]):
        sp, sm = robot.sole_pose(qp, side), robot.sole_pose(qm, side)
        lin = (sp.translation - sm.translation) / (2 * EPS)
        ang = pin.log3(sp.rotation @ sm.rotation.T) / (2 * EPS)
        twists.append(np.concatenate((lin, ang)))
    return com, twists[0], twists[1]


# ---------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("stance", SIDES)
def test_limb_jacobians_match_finite_differences(robot, ik, stance):
    """J_i, J_ci and the base terms give the sole twists and the COM velocity of FK (and
    Pinocchio's COM velocity) for a random base twist and joint velocity."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = walking_posture(robot, rng)
        k = ik.limb_kinematics(q, stance)
        base = pin.XYZQUATToSE3(q[:7])
        p_o = base.translation
        v_o, w_o = rng.normal(size=3), rng.normal(size=3)
        qd1, qd2 = rng.normal(size=6), rng.normal(size=6)
        v = np.zeros(robot.pin_model.nv)
        v[:6] = base_twist_to_v(q, v_o, w_o)
        v[leg_idx(robot, stance, "v")] = qd1
        v[leg_idx(robot, OTHER[stance], "v")] = qd2
        com_fd, x1_fd, x2_fd = fd_rates(robot, q, v, stance)

        com_model = v_o + np.cross(w_o, k.com - p_o) + k.Jc1 @ qd1 + k.Jc2 @ qd2
        np.testing.assert_allclose(com_model, com_fd, atol=FD_TOL)
        np.testing.assert_allclose(com_model, robot.com_velocity(q, v), atol=1e-12)
        for r, J, qd, fd in ((k.r1, k.J1, qd1, x1_fd), (k.r2, k.J2, qd2, x2_fd)):
            twist = np.concatenate((v_o + np.cross(w_o, r - p_o), w_o)) + J @ qd
            np.testing.assert_allclose(twist, fd, atol=FD_TOL)
        np.testing.assert_allclose(k.com, robot.com(q), atol=1e-12)


@pytest.mark.parametrize("stance", SIDES)
def test_x21_and_jt_match_finite_differences_with_stance_fixed(robot, ik, stance):
    """With the stance sole at rest, eq. (25)/(26) give the swing twist and J_t the COM velocity."""
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = walking_posture(robot, rng)
        k = ik.limb_kinematics(q, stance)
        p_o = pin.XYZQUATToSE3(q[:7]).translation
        qd1, x2d = rng.normal(size=6), rng.normal(size=6)
        qd2 = np.linalg.solve(k.J2, x2d + k.X21 @ k.J1 @ qd1)  # eq. (25), x1' = 0
        w_o = -k.J1[3:] @ qd1  # the base motion that keeps the stance sole at rest
        v_o = -np.cross(w_o, k.r1 - p_o) - k.J1[:3] @ qd1
        v = np.zeros(robot.pin_model.nv)
        v[:6] = base_twist_to_v(q, v_o, w_o)
        v[leg_idx(robot, stance, "v")] = qd1
        v[leg_idx(robot, OTHER[stance], "v")] = qd2
        com_fd, x1_fd, x2_fd = fd_rates(robot, q, v, stance)

        np.testing.assert_allclose(x1_fd, 0.0, atol=FD_TOL)
        np.testing.assert_allclose(x2_fd, x2d, atol=FD_TOL)
        com_model = k.Jt() @ qd1 + k.Jc2 @ np.linalg.solve(k.J2, x2d)
        np.testing.assert_allclose(com_model, com_fd, atol=FD_TOL)


def test_x21_is_eq26(robot, ik):
    """X21 is [[I, [r1 - r2]x], [0, I]] with the world sole positions (eq. 26)."""
    k = ik.limb_kinematics(robot.q_stand, "right")
    d = k.r1 - k.r2
    np.testing.assert_allclose(k.X21[:3, 3:] @ np.array([1.0, 2.0, 3.0]), np.cross(d, [1, 2, 3]))
    np.testing.assert_array_equal(k.X21[:3, :3], np.eye(3))
    np.testing.assert_array_equal(k.X21[3:, 3:], np.eye(3))
    np.testing.assert_array_equal(k.X21[3:, :3], np.zeros((3, 3)))


def test_eq39_step_is_the_newton_step(robot, ik):
    """Moving the joints along the eq. (39) update, with the base following the stance leg,
    gives to first order a trunk rotation e_o, a COM motion dc and a swing twist dx2: the
    update solves the linearised twelve equations exactly (any residual, rotations too)."""
    rng = np.random.default_rng(3)
    for stance in SIDES:
        for _ in range(5):
            q = walking_posture(robot, rng)
            k = ik.limb_kinematics(q, stance)
            e = rng.normal(scale=0.02, size=12)
            dq = eq39_step(k, e)
            plus = stance_fixed_state(robot, q, EPS * dq, stance)
            minus = stance_fixed_state(robot, q, -EPS * dq, stance)
            np.testing.assert_allclose(plus[0].translation, minus[0].translation, atol=1e-12)
            trunk = pin.log3(plus[1] @ minus[1].T) / (2 * EPS)
            com = (plus[2] - minus[2]) / (2 * EPS)
            swing = np.concatenate(
                (
                    (plus[3].translation - minus[3].translation) / (2 * EPS),
                    pin.log3(plus[3].rotation @ minus[3].rotation.T) / (2 * EPS),
                )
            )
            np.testing.assert_allclose(np.concatenate((trunk, com, swing)), e, atol=1e-8)


def test_eq39_step_is_frame_covariant(robot, ik):
    """The update computed in the world frame equals the one in the pelvis frame (the solver's)."""
    rng = np.random.default_rng(4)
    q = walking_posture(robot, rng)
    q_base = q.copy()
    q_base[:7] = pin.SE3ToXYZQUAT(pin.SE3.Identity())
    R = pin.XYZQUATToSE3(q[:7]).rotation
    e_world = rng.normal(scale=0.01, size=12)
    e_base = (np.kron(np.eye(4), R.T) @ e_world).reshape(12)
    dq_world = eq39_step(ik.limb_kinematics(q, "left"), e_world)
    dq_base = eq39_step(ik.limb_kinematics(q_base, "left"), e_base)
    np.testing.assert_allclose(dq_world, dq_base, atol=1e-12)


def test_damped_solve_exact_when_well_conditioned_and_finite_when_singular():
    """damped_solve equals LU on a well-conditioned matrix and stays finite on singular ones."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6)) + 3 * np.eye(6)
    b = rng.normal(size=6)
    np.testing.assert_allclose(damped_solve(A, b, 0.01, 0.01), np.linalg.solve(A, b), rtol=1e-12)
    S = A.copy()
    S[:, 5] = S[:, 4]  # exactly singular
    x = damped_solve(S, b, 0.01, 0.01)
    assert np.all(np.isfinite(x))
    assert np.linalg.norm(x) < 1e3
    assert np.all(np.isfinite(damped_solve(np.zeros((6, 6)), b, 0.01, 0.01)))
    near = A.copy()
    near[:, 5] = near[:, 4] + 1e-9 * rng.normal(size=6)
    x = damped_solve(near, b, 0.01, 0.01)
    assert np.all(np.isfinite(x)) and np.linalg.norm(x) < 1e3


# ---------------------------------------------------------------------------- convergence


def test_stand_pose_is_a_fixed_point(robot, ik):
    """At the stand pose's own targets the IK takes no iteration and returns the stand pose."""
    for stance in SIDES:
        t = targets_of(robot, robot.q_stand, stance)
        res = ik.solve(t, robot.q_stand)
        assert res.iterations == 0
        np.testing.assert_allclose(res.q[7:], robot.q_stand[7:], atol=1e-12)
        np.testing.assert_allclose(res.q[:3], robot.q_stand[:3], atol=1e-12)


@pytest.mark.parametrize("stance", SIDES)
def test_reaches_random_reachable_targets_from_the_stand_pose(robot, ik, stance):
    """From the stand pose, FK-generated targets are reached (< 0.1 mm, < 1e-4 rad) within the
    joint limits, and the residual norm decreases strictly at every iteration."""
    rng = np.random.default_rng(6)
    iterations = []
    for _ in range(30):
        q_t = walking_posture(robot, rng)
        t = targets_of(robot, q_t, stance)
        res = ik.solve(t, robot.q_stand)
        assert_reached(robot, res.q, t)
        assert res.com_error < 1e-5 and res.swing_position_error < 1e-5
        assert res.swing_rotation_error < 1e-5 and res.base_rotation_error < 1e-5
        assert len(res.history) == res.iterations + 1
        assert np.all(np.diff(res.history) < 0), res.history
        iterations.append(res.iterations)
    assert max(iterations) <= 10, iterations


def test_reaches_targets_from_an_arbitrary_posture(robot, ik):
    """From random postures (not the stand pose), stand-like targets with an upright trunk are
    reached with a strictly decreasing residual (the paper's Fig. 14 check)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        q0 = walking_posture(robot, rng, spread=0.35)
        stance = SIDES[rng.integers(2)]
        t0 = targets_of(robot, robot.q_stand, stance)
        t = IKTargets(
            stance,
            t0.stance_sole,
            t0.com + rng.uniform([-0.05, -0.1, -0.04], [0.05, 0.1, 0.0]),
            pin.SE3(
                t0.swing_sole.rotation,
                t0.swing_sole.translation + rng.uniform([-0.15, -0.03, 0.0], [0.15, 0.03, 0.06]),
            ),
        )
        res = ik.solve(t, q0)
        assert_reached(robot, res.q, t)
        assert np.all(np.diff(res.history) < 0), res.history


def test_agrees_with_an_independent_gauss_newton_solver(robot, tight_ik):
    """The eq. (39) solution equals a plain stacked-Jacobian Gauss-Newton on all 18 constraints
    over the full 18-dof configuration (pin.integrate), from the same guess, to 1e-6 rad."""
    rng = np.random.default_rng(8)
    model, data = robot.pin_model, robot.pin_model.createData()
    fids = robot.sole_frame_ids
    for trial in range(6):
        stance = SIDES[trial % 2]
        t = targets_of(robot, walking_posture(robot, rng, spread=0.1), stance)
        q0 = walking_posture(robot, rng, spread=0.05)
        q0[7:] = 0.5 * (q0[7:] + robot.q_stand[7:])
        res = tight_ik.solve(t, q0)

        q = q0.copy()  # reference: Newton on [stance pose, COM, swing pose, trunk rotation]
        for _ in range(50):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            r, J = [], []
            for side, ref in ((stance, t.stance_sole), (OTHER[stance], t.swing_sole)):
                err = ref.actInv(data.oMf[fids[side]])
                r.append(pin.log6(err).vector)
                J.append(
                    pin.Jlog6(err)
                    @ pin.getFrameJacobian(model, data, fids[side], pin.ReferenceFrame.LOCAL)
                )
            r.append(pin.centerOfMass(model, data, q) - t.com)
            J.append(pin.jacobianCenterOfMass(model, data, q))
            R_base = pin.XYZQUATToSE3(q[:7]).rotation
            r_rot = t.base_rotation.T @ R_base
            r.append(pin.log3(r_rot))
            Jb = np.zeros((3, model.nv))
            Jb[:, 3:6] = pin.Jlog3(r_rot)
            J.append(Jb)
            r, J = np.concatenate(r), np.vstack(J)
            if np.linalg.norm(r) < 1e-13:
                break
            q = pin.integrate(model, q, -np.linalg.solve(J, r))
        assert np.linalg.norm(r) < 1e-12
        np.testing.assert_allclose(res.q[7:], q[7:], atol=1e-6)
        np.testing.assert_allclose(res.q[:3], q[:3], atol=1e-6)


def test_double_support_either_leg_as_limb_1(robot, tight_ik):
    """In double support (the other sole's reference = its fixed pose) both choices of limb 1
    reach the same posture with both soles on their poses."""
    q = robot.q_stand.copy()
    q[0] += 0.02
    left = pin.SE3(np.eye(3), np.array([0.15, 0.15, 0.0]))
    right = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, -0.1), np.array([-0.1, -0.16, 0.0]))
    com = np.array([0.04, -0.02, 0.56])
    sols = {}
    for stance in SIDES:
        soles = {"left": left, "right": right}
        t = IKTargets(stance, soles[stance], com, soles[OTHER[stance]])
        res = tight_ik.solve(t, q)
        assert_reached(robot, res.q, t)
        for side in SIDES:
            pose = robot.sole_pose(res.q, side)
            np.testing.assert_allclose(pose.translation, soles[side].translation, atol=1e-9)
            np.testing.assert_allclose(pose.rotation, soles[side].rotation, atol=1e-9)
        sols[stance] = res.q
    np.testing.assert_allclose(sols["left"][7:], sols["right"][7:], atol=1e-6)


def test_nonzero_base_rotation_is_held(robot, ik):
    """A given (non-identity) trunk orientation is held while COM and swing sole are reached."""
    rng = np.random.default_rng(9)
    t0 = targets_of(robot, robot.q_stand, "left")
    rot = pin.rpy.rpyToMatrix(0.05, 0.1, -0.08)
    t = IKTargets(
        "left",
        t0.stance_sole,
        t0.com + [0.02, 0.05, -0.01],
        pin.SE3(t0.swing_sole.rotation, t0.swing_sole.translation + [0.1, 0, 0.03]),
        base_rotation=rot,
    )
    res = ik.solve(t, walking_posture(robot, rng, spread=0.05))
    assert_reached(robot, res.q, t)


# ---------------------------------------------------------------------------- failures


def test_swing_step_of_1_5_m_raises(robot, ik):
    """A 1.5 m swing step is beyond reach: IKError names swing_sole with its residual and time."""
    t0 = targets_of(robot, robot.q_stand, "right")
    far = pin.SE3(t0.swing_sole.rotation, t0.swing_sole.translation + [1.5, 0.0, 0.0])
    with pytest.raises(IKError) as info:
        ik.solve(IKTargets("right", t0.stance_sole, t0.com, far), robot.q_stand, time=2.5)
    err = info.value
    assert err.target == "swing_sole"
    assert 0.5 < err.residual < 1.6 and np.isfinite(err.residual)
    assert err.time == 2.5 and err.iterations >= 1
    assert "t=2.500 s" in str(err) and "swing_sole" in str(err)


def test_com_above_straight_legs_raises(robot, ik):
    """A COM 0.3 m above what straight legs allow raises IKError on com, the knees at 0."""
    q = pin.neutral(robot.pin_model)  # straight legs, soles on the ground
    q[2] -= robot.sole_pose(q, "left").translation[2]
    t0 = targets_of(robot, q, "left")
    t = IKTargets("left", t0.stance_sole, t0.com + [0.0, 0.0, 0.3], t0.swing_sole)
    with pytest.raises(IKError) as info:
        ik.solve(t, robot.q_stand, time=0.1)
    assert info.value.target == "com"
    assert 0.25 < info.value.residual < 0.31
    assert "left_knee=0.000" in str(info.value) and "right_knee=0.000" in str(info.value)


def test_target_beyond_a_joint_limit_raises_and_names_the_joint(robot, ik):
    """A swing-sole yaw of 1 rad (hip yaw limit 0.7 rad) raises IKError naming the limit."""
    t0 = targets_of(robot, robot.q_stand, "right")
    yawed = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 1.0), t0.swing_sole.translation)
    with pytest.raises(IKError) as info:
        ik.solve(IKTargets("right", t0.stance_sole, t0.com, yawed), robot.q_stand)
    assert info.value.target == "swing_sole_rotation"
    assert "left_hip_yaw=0.700" in str(info.value)


def test_iteration_limit_raises(robot):
    """With too few iterations for a far target, IKError reports the iteration limit."""
    ik1 = WholeBodyIK(robot, max_iterations=1)
    t0 = targets_of(robot, robot.q_stand, "right")
    t = IKTargets("right", t0.stance_sole, t0.com + [0.05, -0.1, -0.05], t0.swing_sole)
    with pytest.raises(IKError, match="iteration limit") as info:
        ik1.solve(t, robot.q_stand)
    assert info.value.iterations == 1 and info.value.target == "com"


@pytest.mark.parametrize("side", SIDES)
def test_straight_knee_target_gives_no_nan(robot, ik, side):
    """Targets that need a straight knee (singular J) give a finite answer or a finite IKError."""
    q = robot.q_stand.copy()
    idx = leg_idx(robot, side)
    q[idx[2]], q[idx[3]], q[idx[4]] = 0.0, 0.0, 0.0
    for stance in SIDES:
        t = targets_of(robot, q, stance)
        for q0 in (robot.q_stand, q):
            try:
                res = ik.solve(t, q0)
            except IKError as err:
                assert np.isfinite(err.residual) and err.residual < 1e-3
            else:
                assert np.all(np.isfinite(res.q))
                assert_reached(robot, res.q, t)
                assert res.q[idx[3]] >= 0.0


def test_knee_never_flips(robot, ik):
    """Solutions keep both knees within [0, 2.4] rad, even from a guess with negative knees."""
    rng = np.random.default_rng(10)
    q0 = robot.q_stand.copy()
    for side in SIDES:
        q0[leg_idx(robot, side)[3]] = -0.5
    for _ in range(10):
        t = targets_of(robot, walking_posture(robot, rng), "left")
        res = ik.solve(t, q0)
        for side in SIDES:
            assert 0.0 <= res.q[leg_idx(robot, side)[3]] <= 2.4


def test_bad_inputs_raise_value_error(robot, ik):
    """Malformed targets, guesses and settings raise ValueError at the boundary."""
    t0 = targets_of(robot, robot.q_stand, "left")
    with pytest.raises(ValueError, match="stance"):
        IKTargets("middle", t0.stance_sole, t0.com, t0.swing_sole)
    with pytest.raises(ValueError, match="com"):
        IKTargets("left", t0.stance_sole, [0.0, np.nan, 0.5], t0.swing_sole)
    with pytest.raises(ValueError, match="com"):
        IKTargets("left", t0.stance_sole, [0.0, 0.5], t0.swing_sole)
    with pytest.raises(ValueError, match="base_rotation"):
        IKTargets("left", t0.stance_sole, t0.com, t0.swing_sole, base_rotation=2 * np.eye(3))
    with pytest.raises(ValueError, match="swing_sole"):
        IKTargets("left", t0.stance_sole, t0.com, np.eye(4))
    with pytest.raises(ValueError, match="q_init"):
        ik.solve(t0, robot.q_stand[:12])
    with pytest.raises(ValueError, match="q_init"):
        ik.solve(t0, np.full(19, np.nan))
    for kwargs in (
        {"max_iterations": 0},
        {"tolerance": 0.0},
        {"rotation_tolerance": -1.0},
        {"max_joint_step": 0.0},
        {"max_damping": -1.0},
    ):
        with pytest.raises(ValueError):
            WholeBodyIK(robot, **kwargs)


# ---------------------------------------------------------------------------- warm start


@pytest.mark.parametrize("stance", SIDES)
def test_warm_start_along_a_1khz_reference_takes_few_iterations(robot, ik, stance):
    """Warm-started along a 1 kHz reference (COM at 0.3 m/s, swing sole on a SwingTrajectory),
    every tick converges in at most 3 iterations."""
    sign = 1.0 if stance == "left" else -1.0
    stance_sole = pin.SE3(np.eye(3), np.array([0.0, 0.15 * sign, 0.0]))
    swing = SwingTrajectory(
        start=[-0.15, -0.15 * sign, 0.0],
        end=[0.15, -0.15 * sign, 0.0],
        t_start=0.0,
        duration=0.6,
        clearance=0.05,
    )
    com0 = np.array([-0.09, 0.1 * sign, 0.57])
    q = robot.q_stand
    iterations = []
    for tick in range(601):
        time = tick * 1e-3
        com = com0 + np.array([0.3 * time, -0.05 * sign * np.sin(np.pi * time / 0.6), 0.0])
        t = IKTargets(stance, stance_sole, com, pin.SE3(np.eye(3), swing.sample(time).position))
        res = WholeBodyIK.solve(ik, t, q, time=time)
        assert res.com_error < 1e-5 and res.swing_position_error < 1e-5
        if tick > 0:
            iterations.append(res.iterations)
        q = res.q
    assert max(iterations) <= 3, np.bincount(iterations)


def test_limb_kinematics_type(robot, ik):
    """limb_kinematics returns LimbKinematics with the documented shapes."""
    k = ik.limb_kinematics(robot.q_stand, "left")
    assert isinstance(k, LimbKinematics)
    assert k.J1.shape == k.J2.shape == k.X21.shape == (6, 6)
    assert k.Jc1.shape == k.Jc2.shape == k.Jt().shape == (3, 6)


def test_a_stopped_iteration_within_the_acceptance_bounds_is_its_last_iterate(robot):
    """One update towards a far COM target: beyond the tolerances, so the default IK
    raises; with acceptance bounds above the residuals the same stop returns its last
    iterate, ``converged = False``, and that configuration's own forward kinematics
    (Pinocchio, independent of the solver's bookkeeping) gives the residuals reported,
    the stance sole where it was."""
    t0 = targets_of(robot, robot.q_stand, "right")
    t = IKTargets("right", t0.stance_sole, t0.com + [0.05, -0.1, -0.05], t0.swing_sole)
    with pytest.raises(IKError):
        WholeBodyIK(robot, max_iterations=1).solve(t, robot.q_stand)
    res = WholeBodyIK(
        robot, max_iterations=1, accept_tolerance=0.5, accept_rotation_tolerance=0.5
    ).solve(t, robot.q_stand)
    assert not res.converged and res.iterations == 1
    assert res.com_error > 1e-5
    r = world_residuals(robot, res.q, t)
    assert r[0] < 1e-9 and r[1] < 1e-9  # the stance sole
    np.testing.assert_allclose(r[3], res.com_error, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r[4], res.swing_position_error, rtol=1e-9, atol=1e-12)
    # Bounds below that residual: the stop raises again.
    bound = max(0.5 * res.com_error, 1e-5)
    tight = WholeBodyIK(robot, max_iterations=1, accept_tolerance=bound)
    with pytest.raises(IKError, match="iteration limit"):
        tight.solve(t, robot.q_stand)


def test_acceptance_bounds_below_the_tolerances_are_refused(robot):
    with pytest.raises(IKInputError, match="accept"):
        WholeBodyIK(robot, tolerance=1e-4, accept_tolerance=1e-5)
