"""The compiled IK (robot/ik_kernels.py, nb_linalg.py, nb_spatial.py) against its references:
Pinocchio, LAPACK, the numpy eq. (39) step, and the solver loop written in numpy in the world
frame."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import lapack

from biped_dcm.errors import IKError
from biped_dcm.robot import eq39_kernels, nb_linalg, nb_spatial
from biped_dcm.robot.ik import IKTargets, WholeBodyIK, damped_solve, eq39_step
from biped_dcm.robot.layout import Buffer
from biped_dcm.robot.model import LEG_JOINTS, SIDES, RobotModel

OTHER = {"left": "right", "right": "left"}
THRESHOLD = 0.01  # the solver's default singular_threshold and max_damping
REACH = 1.5  # stand-like targets scaled so that some are out of reach
STOPS = "iteration limit reached|the residual stopped decreasing"


@pytest.fixture(scope="module")
def ik(robot: RobotModel) -> WholeBodyIK:
    """One solver with the default settings."""
    return WholeBodyIK(robot)


def leg_idx(robot: RobotModel, side: str) -> np.ndarray:
    names = list(robot.joint_names)
    return np.array([robot.pin_idx_q[names.index(j)] for j in LEG_JOINTS[side]])


def random_posture(robot: RobotModel, rng: np.random.Generator, knee: float | None = None):
    """Stand pose with random joint offsets and base pose; ``knee`` sets one knee angle."""
    model = robot.pin_model
    q = robot.q_stand.copy()
    q[7:] = np.clip(
        q[7:] + rng.uniform(-0.3, 0.3, 12),
        model.lowerPositionLimit[7:],
        model.upperPositionLimit[7:],
    )
    if knee is not None:
        q[leg_idx(robot, SIDES[rng.integers(2)])[3]] = knee
    base = pin.SE3(pin.exp3(rng.uniform(-0.3, 0.3, 3)), rng.uniform(-0.5, 0.5, 3))
    q[:7] = pin.SE3ToXYZQUAT(base)
    return q


def gecon(A: np.ndarray) -> float:
    """The reference's singularity measure: LAPACK's estimate of 1 / |A^-1|_1."""
    lu, _, info = lapack.dgetrf(A)
    return lapack.dgecon(lu, 1.0, norm="1")[0] if info == 0 else 0.0


# ---------------------------------------------------------------------------- small math


def test_log3_matches_pinocchio():
    """log3 equals pin.log3 for angles from 0 through the Taylor switch-over (eps^(1/3)) to pi."""
    rng = np.random.default_rng(20)
    out = np.empty(3)
    angles = (0.0, 1e-12, 1e-8, 6e-6, 6.1e-6, 1e-4, 0.1, 1.0, 2.5, np.pi - 1e-2, np.pi - 1e-6)
    for angle in (*angles, np.pi):
        for _ in range(20):
            axis = rng.normal(size=3)
            R = pin.exp3(angle * axis / np.linalg.norm(axis))
            nb_spatial.log3(R, out)
            # acos and the near-pi square root amplify the last bit of R's trace.
            tol = 1e-18 if angle < 1e-3 else (1e-13 if angle < 3.1 else 1e-10)
            np.testing.assert_allclose(out, pin.log3(R), rtol=0, atol=tol, err_msg=f"{angle}")


def test_quaternion_matches_pinocchio():
    """quaternion_xyzw equals pin.Quaternion(R).coeffs() on both branches (trace > 0 and <= 0)."""
    rng = np.random.default_rng(21)
    out = np.empty(4)
    for angle in (0.0, 0.3, 1.5, 2.5, 3.0, np.pi):
        for _ in range(20):
            axis = rng.normal(size=3)
            R = pin.exp3(angle * axis / np.linalg.norm(axis))
            nb_spatial.quaternion_xyzw(R, out)
            np.testing.assert_allclose(out, pin.Quaternion(R).coeffs(), rtol=0, atol=5e-16)


def test_frame_jacobian_is_pinocchios(robot):
    """The LOCAL_WORLD_ALIGNED sole Jacobians from data.J equal getFrameJacobian's to rounding,
    the leg's six columns (the IK's) and the whole width with the other columns zero (the
    QP's)."""
    rng = np.random.default_rng(22)
    model, data = robot.pin_model, robot.pin_model.createData()
    out = np.empty((6, 6))
    full = np.empty((6, model.nv))
    for _ in range(20):
        pin.computeJointJacobians(model, data, random_posture(robot, rng))
        for side in SIDES:
            fid = robot.sole_frame_ids[side]
            pin.updateFramePlacement(model, data, fid)
            v0 = robot.pin_idx_v[list(robot.joint_names).index(LEG_JOINTS[side][0])]
            p = data.oMf[fid].translation
            nb_spatial.frame_jacobian_lwa_block(data.J, p, v0, out)
            J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            ref = J[:, v0 : v0 + 6]
            np.testing.assert_allclose(out, ref, rtol=0, atol=1e-15 * np.abs(ref).max())
            chain = np.zeros(model.nv, np.int64)
            chain[:6] = 1  # the base joint
            chain[v0 : v0 + 6] = 1
            full[:] = np.nan
            nb_spatial.frame_jacobian_lwa(data.J, p, chain, full)
            np.testing.assert_allclose(full, J, rtol=0, atol=1e-15 * np.abs(J).max())


# ---------------------------------------------------------------------------- 6 x 6 solves


def test_inverse_norm_estimate_matches_lapack_gecon():
    """The singularity measure equals LAPACK dgecon's (anorm = 1) for condition numbers up to 1e8,
    where it is often well above the exact 1 / |A^-1|_1 (an estimate, as in the reference)."""
    rng = np.random.default_rng(23)
    x, v, isgn, piv = np.empty(6), np.empty(6), np.empty(6, np.int64), np.empty(6, np.int64)
    above = 0
    for cond in (1.0, 1e3, 1e8):
        for _ in range(100):
            U, _, Vt = np.linalg.svd(rng.normal(size=(6, 6)))
            A = U @ np.diag(np.geomspace(1.0, 1.0 / cond, 6)) @ Vt
            LU = A.copy()
            assert nb_linalg.lu_factor(LU, piv)
            s = nb_linalg.inverse_norm_estimate(LU, x, v, isgn)
            np.testing.assert_allclose(s, gecon(A), rtol=1e-14 * cond)
            above += s > 1.01 / np.abs(np.linalg.inv(A)).sum(axis=0).max()
    assert above > 10


def test_damped_solve_into_matches_damped_solve():
    """damped_solve_into equals damped_solve: plain LU when well conditioned, the damped
    least-squares solution below the threshold and at exactly singular matrices."""
    rng = np.random.default_rng(24)
    work = Buffer(nb_linalg.SOLVE_WORK).array[0]
    damped = 0
    for trial in range(300):
        A = rng.normal(size=(6, 6))
        if trial % 3 == 1:  # near singular: damping active
            A[:, 5] = A[:, 4] + 10.0 ** -rng.uniform(2, 12) * rng.normal(size=6)
        elif trial % 3 == 2:
            A[:, 5] = A[:, 4]  # exactly singular (a zero pivot, or nearly)
        B = rng.normal(size=(6, 1 + trial % 7))
        X = np.empty_like(B)
        nb_linalg.damped_solve_into(A, B, X, THRESHOLD, THRESHOLD, work)
        ref = damped_solve(A, B, THRESHOLD, THRESHOLD)
        s = gecon(A)
        if s < THRESHOLD:  # both solve A A^T + l^2 I: rounding amplified by its condition
            damped += 1
            lam2 = max(THRESHOLD**2 * (1.0 - (s / THRESHOLD) ** 2), 1e-12)
            cond = np.linalg.cond(A @ A.T + lam2 * np.eye(6))
        else:
            cond = np.linalg.cond(A)
        tol = 1e-15 * cond * max(1.0, np.abs(ref).max())
        np.testing.assert_allclose(X, ref, rtol=0, atol=tol)
        assert np.all(np.isfinite(X))
    assert damped > 150
    nb_linalg.damped_solve_into(np.zeros((6, 6)), B, X, THRESHOLD, THRESHOLD, work)
    np.testing.assert_array_equal(X, damped_solve(np.zeros((6, 6)), B, THRESHOLD, THRESHOLD))


@pytest.mark.parametrize("stance", SIDES)
def test_kernel_step_equals_eq39_step(robot, ik, stance):
    """eq39_into equals eq39_step (1e-12) at random postures, half of them with a straight or
    nearly straight knee where the damped inverse takes over."""
    rng = np.random.default_rng(25 + SIDES.index(stance))
    dq, work = np.empty(12), Buffer(eq39_kernels.EQ39_WORK).array[0]
    damped = 0
    for trial in range(100):
        knee = None if trial % 2 else float(rng.choice((0.0, 1e-6, 1e-3, 0.03, 0.08)))
        k = ik.limb_kinematics(random_posture(robot, rng, knee), stance)
        e = rng.normal(scale=0.02, size=12)
        ref = eq39_step(k, e, ik.damping)
        args = (k.J1, k.J2, k.Jc1, k.Jc2, k.com, k.r1, k.r2, e, *ik.damping, dq, work)
        eq39_kernels.eq39_into(*args)
        np.testing.assert_allclose(dq, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))
        damped += gecon(k.J2) < THRESHOLD
    assert damped >= 10


# ---------------------------------------------------------------------------- the solver


class _RefFailure(Exception):
    pass


def reference_solve(
    ik_ref: WholeBodyIK, robot: RobotModel, t: IKTargets, q0: np.ndarray, counts: dict
):
    """The solver's iteration in numpy: the residual from world forward kinematics
    (pin.log3), eq39_step on limb_kinematics, the base from the stance leg (pin.SE3).

    Returns ``(q, iterations, history)`` and adds to ``counts`` the capped steps, halvings
    and damped solves; raises _RefFailure(reason, target, residual) when it fails."""
    model = robot.pin_model
    stance, swing = t.stance, OTHER[t.stance]
    idx = np.concatenate((leg_idx(robot, stance), leg_idx(robot, swing)))
    lower, upper = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
    rot_tol, tol = ik_ref.rotation_tolerance, ik_ref.tolerance
    tol = np.array((rot_tol, tol, tol, rot_tol))

    def evaluate(joints):
        q = pin.neutral(model)
        q[idx] = joints
        # The step in the pelvis frame, as the solver: damped_solve's 1-norm measure is not
        # rotation invariant, so a world-frame step differs where the damping is active.
        k = ik_ref.limb_kinematics(q, stance)
        base = t.stance_sole * robot.sole_pose(q, stance).inverse()
        q[:7] = pin.SE3ToXYZQUAT(base)
        e = np.concatenate(
            (
                pin.log3(t.base_rotation @ base.rotation.T),
                t.com - robot.com(q),
                t.swing_sole.translation - robot.sole_pose(q, swing).translation,
                pin.log3(t.swing_sole.rotation @ robot.sole_pose(q, swing).rotation.T),
            )
        )
        return q, k, (e.reshape(4, 3) @ base.rotation).reshape(12)

    joints = np.clip(q0[idx], lower, upper)
    q, k, e = evaluate(joints)
    history = [np.linalg.norm(e)]
    while True:
        errors = np.linalg.norm(e.reshape(4, 3), axis=1)
        if np.all(errors < tol):
            return q, len(history) - 1, history
        worst = int(np.argmax(errors / tol))
        target = ("base_rotation", "com", "swing_sole", "swing_sole_rotation")[worst]
        if len(history) - 1 == ik_ref.max_iterations:
            raise _RefFailure("iteration limit reached", target, errors[worst])
        dq = eq39_step(k, e, ik_ref.damping)
        counts["damped"] += gecon(k.J2) < THRESHOLD
        alpha = min(1.0, ik_ref.max_joint_step / np.abs(dq).max())
        counts["capped"] += alpha < 1.0
        for _ in range(ik_ref.max_halvings + 1):
            trial = np.clip(joints + alpha * dq, lower, upper)
            q_new, k_new, e_new = evaluate(trial)
            if np.linalg.norm(e_new) < history[-1]:
                break
            alpha *= 0.5
            counts["halvings"] += 1
        else:
            raise _RefFailure("the residual stopped decreasing", target, errors[worst])
        joints, q, k, e = trial, q_new, k_new, e_new
        history.append(np.linalg.norm(e))


@pytest.mark.parametrize("max_joint_step", [0.5, 3.0])
def test_solver_equals_the_numpy_reference_loop(robot, max_joint_step):
    """solve() (kernels) follows the numpy loop on world forward kinematics: same iterations,
    histories and solutions, and failures naming the same target with the same residual, over
    targets that need capped steps, halvings (long steps allowed) and damped solves."""
    rng = np.random.default_rng(26)
    ik = WholeBodyIK(robot, max_joint_step=max_joint_step)
    ik_ref = WholeBodyIK(robot, max_joint_step=max_joint_step)
    totals = {"capped": 0, "halvings": 0, "damped": 0, "failures": 0, "solves": 0}
    stand = {
        s: IKTargets(
            s,
            robot.sole_pose(robot.q_stand, s),
            robot.com(robot.q_stand),
            robot.sole_pose(robot.q_stand, OTHER[s]),
        )
        for s in SIDES
    }
    for trial in range(60):
        stance = SIDES[trial % 2]
        t0 = stand[stance]
        kind = trial % 3
        if kind == 0:  # FK targets of a random posture, trunk tilted as there
            q_t = random_posture(
                robot, rng, knee=float(rng.choice((0.0, 0.05))) if trial % 4 else None
            )
            t = IKTargets(
                stance,
                robot.sole_pose(q_t, stance),
                robot.com(q_t),
                robot.sole_pose(q_t, OTHER[stance]),
                pin.XYZQUATToSE3(q_t[:7]).rotation.copy(),
            )
            q0 = robot.q_stand
        else:  # stand-like targets, from a random posture; some out of reach
            reach = 1.0 if kind == 1 else REACH
            t = IKTargets(
                stance,
                t0.stance_sole,
                t0.com + reach * rng.uniform([-0.05, -0.1, -0.04], [0.05, 0.1, 0.02]),
                pin.SE3(
                    t0.swing_sole.rotation,
                    t0.swing_sole.translation
                    + reach * rng.uniform([-0.15, -0.03, 0.0], [0.15, 0.03, 0.06]),
                ),
            )
            q0 = random_posture(robot, rng)
        try:
            counts = {"capped": 0, "halvings": 0, "damped": 0}
            q_ref, iterations, history = reference_solve(ik_ref, robot, t, q0, counts)
        except _RefFailure as failure:
            _, target, residual = failure.args
            # Out of reach the residual stalls, its decreases at rounding level: which of
            # the two stops (no decrease, iteration limit) comes first is then up to the
            # last bit, the target and the residual are not.
            with pytest.raises(IKError, match=STOPS) as info:
                ik.solve(t, q0)
            assert info.value.target == target
            np.testing.assert_allclose(info.value.residual, residual, rtol=1e-6)
            totals["failures"] += 1
            continue
        res = ik.solve(t, q0)
        assert res.iterations == iterations
        np.testing.assert_allclose(res.history, history, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(res.q, q_ref, rtol=0, atol=1e-9)
        for key, n in counts.items():
            totals[key] += n
        totals["solves"] += 1
    exercised = ("capped" if max_joint_step < 1.0 else "halvings", "damped", "failures", "solves")
    assert min(totals[key] for key in exercised) >= 2, totals


def test_warm_start_reuses_pinocchio_only_when_valid(robot):
    """A solve warm-started from the last solution equals a fresh solver's, also after
    limb_kinematics moved Pinocchio's data elsewhere and across a stance switch."""
    rng = np.random.default_rng(27)
    ik = WholeBodyIK(robot)
    t0 = IKTargets(
        "left",
        robot.sole_pose(robot.q_stand, "left"),
        robot.com(robot.q_stand),
        robot.sole_pose(robot.q_stand, "right"),
    )
    q = robot.q_stand
    for tick in range(30):
        stance = "left" if tick < 15 else "right"
        soles = {"left": t0.stance_sole, "right": t0.swing_sole}
        t = IKTargets(
            stance, soles[stance], t0.com + [0.0, 0.002 * tick, -0.001 * tick], soles[OTHER[stance]]
        )
        if tick % 5 == 3:
            ik.limb_kinematics(random_posture(robot, rng), "right")
        res = ik.solve(t, q)
        fresh = WholeBodyIK(robot).solve(t, q)
        np.testing.assert_array_equal(res.q, fresh.q)
        assert res.history == fresh.history
        q = res.q


def test_solution_does_not_depend_on_input_alignment(robot, ik):
    """Copies of the inputs at different memory offsets give bit-identical solutions."""
    t = IKTargets(
        "right",
        robot.sole_pose(robot.q_stand, "right"),
        robot.com(robot.q_stand) + [0.01, -0.03, -0.02],
        robot.sole_pose(robot.q_stand, "left"),
    )
    results = []
    for offset in range(4):
        buf = np.empty(19 + offset)
        q0 = buf[offset:]
        q0[:] = robot.q_stand
        com = np.empty(3 + offset)[offset:]
        com[:] = t.com
        ik._q_eval[:] = np.nan  # force the Pinocchio pass
        res = ik.solve_trusted(
            "right",
            t.stance_sole.rotation,
            t.stance_sole.translation,
            com,
            t.swing_sole.rotation,
            t.swing_sole.translation,
            q0,
        )
        results.append(res.q.tobytes())
    assert len(set(results)) == 1


def test_solve_trusted_raises_ik_error_naming_the_target(robot, ik):
    """solve_trusted (the 1 kHz path) raises IKError naming the target and the time."""
    t0 = ik.solve(
        IKTargets(
            "left",
            robot.sole_pose(robot.q_stand, "left"),
            robot.com(robot.q_stand),
            robot.sole_pose(robot.q_stand, "right"),
        ),
        robot.q_stand,
    )
    sole = robot.sole_pose(robot.q_stand, "right")
    with pytest.raises(IKError) as info:
        ik.solve_trusted(
            "left",
            np.eye(3),
            robot.sole_pose(robot.q_stand, "left").translation,
            robot.com(robot.q_stand),
            np.eye(3),
            sole.translation + [1.5, 0.0, 0.0],
            t0.q,
            1.25,
        )
    assert info.value.target == "swing_sole" and info.value.time == 1.25
    assert "t=1.250 s" in str(info.value)
