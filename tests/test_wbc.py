"""The whole-body QP (biped_dcm.robot.wbc), checked independently of its own matrices.

- the CoP, friction and unilaterality are recomputed from the returned corner forces and
  corner positions from Pinocchio's sole frames;
- Newton-Euler is checked with Pinocchio's RNEA on the solved acceleration and forces;
- the torques are replayed in MuJoCo (actuators turned into motors, as the backend does):
  without contacts but with the QP's forces applied as external forces MuJoCo must
  reproduce the QP's acceleration exactly; with MuJoCo's own soft contacts the feet's
  CoP must reach the command once the contacts have settled;
- the multibody CoP offset is checked against Pinocchio's centroidal momentum rate.
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import quadprog

from biped_dcm.robot import qp_kernels as kern
from biped_dcm.robot.limits import JointLevelLimits, joint_level_limits
from biped_dcm.robot.model import SIDES, RobotModel
from biped_dcm.robot.wbc import SwingTask, WbcError, WbcGains, WholeBodyController

G = 9.81  # [m/s^2] Pinocchio's and MuJoCo's default gravity
BOTH = ("left", "right")
ZERO = np.zeros(18)


# --------------------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def sole_half(mj_scene) -> tuple[float, float]:
    """(half length, half width) of the sole collision box in the MJCF [m]."""
    hx, hy, _ = mj_scene.geom("left_sole_box").size
    np.testing.assert_array_equal(mj_scene.geom("right_sole_box").size, [hx, hy, _])
    return float(hx), float(hy)


@pytest.fixture(scope="module")
def motors(mj_scene) -> mujoco.MjModel:
    """A copy of the scene whose actuators are torque motors (ctrl = torque [N m], clamped to
    the MJCF force range), the same conversion MujocoBackend makes."""
    m = copy.deepcopy(mj_scene)
    m.actuator_gainprm[:] = 0.0
    m.actuator_gainprm[:, 0] = 1.0
    m.actuator_biasprm[:] = 0.0
    m.actuator_ctrllimited[:] = 1
    m.actuator_ctrlrange[:] = m.actuator_forcerange
    return m


def corners_in_world(robot: RobotModel, q: np.ndarray, stance, wbc) -> np.ndarray:
    """World positions (4 k, 3) of the stance soles' corners, from Pinocchio's sole frames,
    in the order of ``WbcSolution.forces`` (stance order, then ``wbc.corners_in_sole``)."""
    pts = []
    for side in stance:
        pose = robot.sole_pose(q, side)
        pts.extend(pose.translation + pose.rotation @ c for c in wbc.corners_in_sole)
    return np.array(pts)


def cop_of(forces: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """CoP (2,) [m] of vertical corner forces."""
    fz = forces[:, 2]
    return fz @ corners[:, :2] / fz.sum()


def rnea_with_forces(robot, q, v, dv, forces, corners, stance) -> np.ndarray:
    """Pinocchio RNEA (18,) with the corner forces acting on the feet's joints."""
    model = robot.pin_model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    for k, side in enumerate(stance):
        joint = model.frames[robot.sole_frame_ids[side]].parentJoint
        for c in range(4):
            p, f = corners[4 * k + c], forces[4 * k + c]
            # world force at p -> wrench about the world origin -> joint frame
            fext[joint] += data.oMi[joint].actInv(pin.Force(f, np.cross(p, f)))
    return pin.rnea(model, data, q, v, dv, fext)


def qacc_mj(robot: RobotModel, q: np.ndarray, v: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """Pinocchio's dv as MuJoCo's qacc (18,).

    Pinocchio's free-flyer dv[0:3] is the derivative of the PELVIS-frame linear velocity;
    MuJoCo's qacc[0:3] that of the WORLD-frame one: R (dv_lin + omega x v_lin).
    """
    a = robot.v_pin_to_mj(dv, q)
    rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    a[0:3] = rotation @ (dv[0:3] + np.cross(v[3:6], v[0:3]))
    return a


def stand_cops(robot, sole_half, n: int, seed: int, margin: float = 0.005) -> np.ndarray:
    """n random points (n, 2) [m] inside the stand keyframe's support polygon, ``margin`` from
    its edges (the two soles side by side: their hull is the bounding rectangle)."""
    q = robot.q_stand
    pts = []
    for side in SIDES:
        pose = robot.sole_pose(q, side)
        hx, hy = sole_half
        pts.append(pose.translation[:2] + np.array([[hx, hy], [-hx, -hy]]))
    pts = np.vstack(pts)
    lo, hi = pts.min(axis=0) + margin, pts.max(axis=0) - margin
    # the soles are level and aligned in x: the hull is the bounding rectangle
    for side in SIDES:
        np.testing.assert_allclose(robot.sole_pose(q, side).rotation, np.eye(3), atol=1e-9)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 2))


def moving_state(robot: RobotModel, seed: int):
    """A single-support state on the left foot: the stand pose with random joint velocities,
    a nearby joint setpoint and a swing-sole reference above the right sole."""
    rng = np.random.default_rng(seed)
    model = robot.pin_model
    q = robot.q_stand.copy()
    v = np.zeros(18)
    v[6:] = rng.normal(0.0, 0.1, 12)
    q_ref = pin.integrate(model, q, np.concatenate([np.zeros(6), rng.normal(0.0, 0.005, 12)]))
    right = robot.sole_pose(q, "right").translation
    swing = SwingTask(
        "right", right + [0.0, 0.0, 0.02], rng.normal(0.0, 0.1, 3), rng.normal(0.0, 1.0, 3)
    )
    cop = robot.sole_pose(q, "left").translation[:2] + rng.uniform(-0.02, 0.02, 2)
    return q, v, q_ref, swing, cop


# --------------------------------------------------------------------------- stand keyframe


def test_stand_cop_equals_the_command(robot, sole_half):
    """On the stand keyframe, for random CoPs inside the support polygon, the solved corner
    forces' CoP (recomputed from Pinocchio's sole corners) equals the command to 1e-6 m."""
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    q = robot.q_stand
    corners = corners_in_world(robot, q, BOTH, wbc)
    for cop in stand_cops(robot, sole_half, 20, seed=1):
        sol = wbc.solve(q, ZERO, q, ZERO, ZERO, BOTH, cop)
        np.testing.assert_allclose(cop_of(sol.forces, corners), cop, atol=1e-6)
        np.testing.assert_allclose(sol.cop, cop, atol=1e-6)


def test_stand_forces_are_unilateral_and_inside_the_friction_pyramid(robot, sole_half):
    """Every corner force has f_z >= 0 and |f_x|, |f_y| <= mu_p f_z (mu_p = the safety factor
    times mu / sqrt(2), mu the scene's sole-floor friction), to the solver's 1e-3 N, and the
    feet carry the weight."""
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    mu = wbc.mu_pyramid
    assert mu <= wbc.limits.friction / np.sqrt(2.0)
    q = robot.q_stand
    for cop in stand_cops(robot, sole_half, 20, seed=2):
        f = wbc.solve(q, ZERO, q, ZERO, ZERO, BOTH, cop).forces
        assert f.shape == (8, 3)
        assert np.all(f[:, 2] >= -1e-3)
        assert np.all(np.abs(f[:, :2]) <= mu * f[:, 2:3] + 1e-3)
        # at rest the vertical forces are close to the weight (the COM barely accelerates)
        assert f[:, 2].sum() == pytest.approx(robot.total_mass * G, rel=0.05)


def test_stand_newton_euler_holds_by_rnea(robot, sole_half):
    """Pinocchio's RNEA on the solved dv with the corner forces on the feet needs no base
    wrench (1e-5 N, N m) and exactly the returned joint torques."""
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    q = robot.q_stand
    corners = corners_in_world(robot, q, BOTH, wbc)
    for cop in stand_cops(robot, sole_half, 10, seed=3):
        sol = wbc.solve(q, ZERO, q, ZERO, ZERO, BOTH, cop)
        tau = rnea_with_forces(robot, q, ZERO, sol.dv, sol.forces, corners, BOTH)
        np.testing.assert_allclose(tau[:6], 0.0, atol=1e-5)
        np.testing.assert_allclose(sol.tau, tau[robot.pin_idx_v], atol=1e-8)


def test_stand_torques_and_forces_reproduce_dv_in_mujoco(robot, sole_half, motors):
    """MuJoCo with contacts off, the QP's torques as motor commands and its corner forces as
    xfrc_applied on the feet, computes the QP's acceleration (1e-5 of its size)."""
    m = copy.deepcopy(motors)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    q = robot.q_stand
    corners = corners_in_world(robot, q, BOTH, wbc)
    for cop in stand_cops(robot, sole_half, 10, seed=4):
        sol = wbc.solve(q, ZERO, q, ZERO, ZERO, BOTH, cop)
        d = replay_without_contacts(m, robot, q, ZERO, sol, corners, BOTH)
        expected = qacc_mj(robot, q, ZERO, sol.dv)
        np.testing.assert_allclose(d.qacc, expected, atol=1e-5 * np.abs(expected).max())


def replay_without_contacts(m, robot, q, v, sol, corners, stance) -> mujoco.MjData:
    """mj_forward at (q, v) with ctrl = the QP torques and the corner forces on the feet."""
    d = mujoco.MjData(m)
    d.qpos[:] = robot.q_pin_to_mj(q)
    d.qvel[:] = robot.v_pin_to_mj(v, q)
    assert np.all(np.abs(sol.tau) < m.actuator_forcerange[:, 1]), "torques would saturate"
    d.ctrl[:] = sol.tau
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    for k, side in enumerate(stance):
        body = m.body(f"{side}_foot").id
        for c in range(4):
            p, f = corners[4 * k + c], sol.forces[4 * k + c]
            d.xfrc_applied[body, :3] += f
            d.xfrc_applied[body, 3:] += np.cross(p - d.xipos[body], f)
    mujoco.mj_forward(m, d)
    return d


def mujoco_cop(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, float]:
    """CoP (2,) [m] and total vertical force [N] of MuJoCo's contacts of the last step."""
    f6 = np.zeros(6)
    num, fz = np.zeros(2), 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        f_world = c.frame.reshape(3, 3).T @ f6[:3]  # frame rows: normal, tangent, tangent
        num += f_world[2] * c.pos[:2]
        fz += f_world[2]
    return num / fz, fz


def test_stand_mujoco_contacts_realise_the_commanded_cop(robot, sole_half, motors):
    """The QP in closed loop with MuJoCo's soft contacts (a torque update every 1 ms step, the
    command held): from 30 ms on, the contact forces' CoP is within 2 mm of the command and
    their vertical sum within 1 % of the QP's.

    Why not one step: MuJoCo's contact forces follow the penetration and its rate
    (solref: 5 ms time constant, critically damped), so from the keyframe's even pressure
    the CoP needs a few time constants to move to an off-centre command (it lands up to
    ~15 mm short after one step near the polygon's edge). After 6 time constants the
    transient is below (1 + 6) e^-6 = 2 % of that; 2 mm leaves room for the feet's slow
    rocking on the soft contact, and is still ~7x tighter than the first-step error.
    """
    wbc_cops = stand_cops(robot, sole_half, 6, seed=5, margin=0.01)
    for cop in wbc_cops:
        wbc = WholeBodyController(robot, sole_half, lip_exact=False)
        d = mujoco.MjData(motors)
        mujoco.mj_resetDataKeyframe(motors, d, motors.key("stand").id)
        q_ref = robot.qpos_mj_to_pin(d.qpos)
        errors, first = [], None
        for tick in range(50):
            q = robot.qpos_mj_to_pin(d.qpos)
            v = robot.qvel_mj_to_pin(d.qvel, d.qpos)
            sol = wbc.solve(q, v, q_ref, ZERO, ZERO, BOTH, cop)
            d.ctrl[:] = sol.tau
            mujoco.mj_step(motors, d)
            p, fz = mujoco_cop(motors, d)
            if tick == 0:
                first = np.linalg.norm(p - cop)
            if tick >= 30:
                errors.append(np.linalg.norm(p - cop))
                assert fz == pytest.approx(sol.forces[:, 2].sum(), rel=0.01)
        assert max(errors) < 2e-3, (cop, max(errors), first)


# --------------------------------------------------------------------------- moving states


@pytest.mark.parametrize("seed", range(4))
def test_single_support_newton_euler_friction_and_cop(robot, sole_half, seed):
    """Single support with joint velocities and a swing task: CoP = command, the friction
    pyramid and f_z >= 0 hold, RNEA needs no base wrench and gives the returned torques
    plus the joint damping MuJoCo will apply."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    corners = corners_in_world(robot, q, ("left",), wbc)
    np.testing.assert_allclose(cop_of(sol.forces, corners), cop, atol=1e-6)
    f = sol.forces
    assert np.all(f[:, 2] >= -1e-3)
    assert np.all(np.abs(f[:, :2]) <= wbc.mu_pyramid * f[:, 2:3] + 1e-3)
    tau = rnea_with_forces(robot, q, v, sol.dv, f, corners, ("left",))
    np.testing.assert_allclose(tau[:6], 0.0, atol=1e-5)
    damping = np.asarray(robot.pin_model.damping)[robot.pin_idx_v]
    expected = tau[robot.pin_idx_v] + damping * v[robot.pin_idx_v]
    np.testing.assert_allclose(sol.tau, expected, atol=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_single_support_torques_reproduce_dv_in_mujoco(robot, sole_half, motors, seed):
    """Moving, in single support: MuJoCo (contacts off, the QP's foot forces applied) turns
    the QP's torques into the QP's acceleration, joint damping and armature included."""
    m = copy.deepcopy(motors)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    corners = corners_in_world(robot, q, ("left",), wbc)
    d = replay_without_contacts(m, robot, q, v, sol, corners, ("left",))
    expected = qacc_mj(robot, q, v, sol.dv)
    np.testing.assert_allclose(d.qacc, expected, atol=1e-5 * np.abs(expected).max())


def centroidal(robot: RobotModel, q, v, dv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COM (3,), COM acceleration (3,) and dL/dt about the COM (3,), from Pinocchio."""
    model = robot.pin_model
    data = model.createData()
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, dv)
    ldot = data.dhg.angular.copy()
    pin.centerOfMass(model, data, q, v, dv)
    return data.com[0].copy(), data.acom[0].copy(), ldot


@pytest.mark.parametrize("seed", range(4))
def test_solved_cop_is_the_multibody_zmp_of_the_solved_motion(robot, sole_half, seed):
    """The forces' CoP equals c - h c''/(g + c_z'') + (e_z x dL/dt) / F_z for the solved motion
    (h: COM height above the soles; dL/dt from Pinocchio), to 1e-6 m
    (docs/design.md#the-multibody-offset)."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    c, ddc, ldot = centroidal(robot, q, v, sol.dv)
    fz = sol.forces[:, 2].sum()
    assert fz == pytest.approx(robot.total_mass * (G + ddc[2]), rel=1e-6)
    h = c[2] - robot.sole_pose(q, "left").translation[2]
    zmp = c[:2] - h * ddc[:2] / (G + ddc[2]) + np.array([-ldot[1], ldot[0]]) / fz
    np.testing.assert_allclose(zmp, sol.cop, atol=1e-6)
    # the motion is not trivial: the angular-momentum term is centimetres
    assert np.linalg.norm(ldot[:2]) / fz > 0.005


@pytest.mark.parametrize("seed", range(4))
def test_lip_exact_shifts_the_cop_by_the_angular_momentum_rate(robot, sole_half, seed):
    """With lip_exact (unfiltered), the next solve's CoP is the command plus
    (e_z x dL/dt) / F_z of the previous solve (dL/dt from Pinocchio on its dv); without it
    the CoP stays at the command."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    plain = WholeBodyController(robot, sole_half, lip_exact=False)
    exact = WholeBodyController(robot, sole_half, lip_exact=True, ldot_filter=0.0)
    first = exact.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    np.testing.assert_allclose(first.cop, cop, atol=1e-6)  # no dL/dt known yet
    _, _, ldot = centroidal(robot, q, v, first.dv)
    offset = np.array([-ldot[1], ldot[0]]) / first.forces[:, 2].sum()
    assert 0.005 < np.linalg.norm(offset)
    shifted = cop + offset
    left = robot.sole_pose(q, "left").translation[:2]
    assert np.all(np.abs(shifted - left) < np.array(sole_half) - 0.005), "offset leaves the sole"
    second = exact.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    np.testing.assert_allclose(second.cop, shifted, atol=1e-6)
    for _ in range(2):
        np.testing.assert_allclose(
            plain.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing).cop, cop, atol=1e-6
        )


@pytest.mark.parametrize("seed", range(4))
def test_lip_exact_fixed_point_puts_the_lip_zmp_on_the_command(robot, sole_half, seed):
    """Repeated solves at one state (unfiltered lip_exact) converge to a CoP at which the COM
    obeys the LIP about the command, c - h c''/(g + c_z'') = p_cmd (0.1 mm); without
    lip_exact it misses by the (centimetre) angular-momentum term."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    sole_z = robot.sole_pose(q, "left").translation[2]

    def lip_zmp(sol) -> np.ndarray:
        c, ddc, _ = centroidal(robot, q, v, sol.dv)
        return c[:2] - (c[2] - sole_z) * ddc[:2] / (G + ddc[2])

    plain = WholeBodyController(robot, sole_half, lip_exact=False)
    miss = np.linalg.norm(
        lip_zmp(plain.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)) - cop
    )
    assert miss > 0.005
    exact = WholeBodyController(robot, sole_half, lip_exact=True, ldot_filter=0.0)
    for _ in range(30):
        sol = exact.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    np.testing.assert_allclose(lip_zmp(sol), cop, atol=1e-4)


# --------------------------------------------------------------------------- the QP solve


def quadprog_optimum(qp) -> np.ndarray:
    """The optimum of a WbcQp by quadprog (min 1/2 x^T G x - a^T x, C^T x >= b), torque
    rows included (the test's scenes bound every motor)."""
    assert np.all(np.isfinite(qp.d_lo)) and np.all(np.isfinite(qp.d_hi))
    C = np.hstack([qp.A.T, -qp.C.T, -qp.D.T, qp.D.T])
    b = np.concatenate([qp.b, np.zeros(qp.C.shape[0]), -qp.d_hi, qp.d_lo])
    return quadprog.solve_qp(qp.H, -qp.g, C, b, len(qp.b))[0]


@pytest.mark.parametrize("seed", range(4))
def test_real_qp_solution_matches_quadprog_and_kkt(robot, sole_half, seed):
    """On real problems (single support with a swing task, and the stand keyframe with an
    off-centre CoP), the solution used equals quadprog's optimum of the same dense QP
    to 1e-9 of its size, and is feasible (A x = b, C x <= 1e-9)."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    for args in (
        (q, v, q_ref, ZERO, ZERO, ("left",), cop, swing),
        (robot.q_stand, ZERO, robot.q_stand, ZERO, ZERO, BOTH,
         stand_cops(robot, sole_half, 4, seed=seed)[seed]),
    ):  # fmt: skip
        wbc.solve(*args)
        qp = wbc.last_qp()
        np.testing.assert_allclose(qp.x, quadprog_optimum(qp), atol=1e-9 * np.abs(qp.x).max())
        np.testing.assert_allclose(qp.A @ qp.x, qp.b, atol=1e-9 * np.abs(qp.b).max())
        assert np.all(qp.C @ qp.x <= 1e-9)
        t = qp.D @ qp.x
        assert np.all(t <= qp.d_hi + 1e-7) and np.all(t >= qp.d_lo - 1e-7)


def test_stale_active_set_guess_still_gives_the_optimum(robot, sole_half):
    """A controller whose remembered corner states are wrong (every corner unloaded, then
    every pyramid row x+ active) returns the same solution as a fresh one (1e-9)."""
    q, v, q_ref, swing, cop = moving_state(robot, 0)
    args = (q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    fresh = WholeBodyController(robot, sole_half, lip_exact=False).solve(*args)
    for stale in (-1, 1):
        wbc = WholeBodyController(robot, sole_half, lip_exact=False)
        wbc.solve(*args)
        wbc.guess_active_set(corner_state=stale)  # the workspace of this contact state
        sol = wbc.solve(*args)
        np.testing.assert_allclose(sol.dv, fresh.dv, atol=1e-9 * np.abs(fresh.dv).max())
        np.testing.assert_allclose(sol.forces, fresh.forces, atol=1e-7)
        np.testing.assert_allclose(sol.tau, fresh.tau, atol=1e-7)


def test_two_controllers_give_bit_identical_results(robot, sole_half):
    """The same sequence of solves on two controllers (their arrays elsewhere in memory)
    gives bit-identical torques, accelerations, forces and CoPs."""
    runs = []
    for _ in range(2):
        wbc = WholeBodyController(robot, sole_half)
        out = []
        for seed in range(4):
            q, v, q_ref, swing, cop = moving_state(robot, seed)
            sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
            out.append(np.concatenate([sol.tau, sol.dv, sol.forces.ravel(), sol.cop]))
        runs.append(np.concatenate(out))
    assert np.array_equal(runs[0], runs[1])


def test_degenerate_sole_raises_wbc_error(robot):
    """A sole of zero size spans no support polygon: WbcError, not a wrong torque."""
    wbc = WholeBodyController(robot, (0.0, 0.0), lip_exact=False)
    q = robot.q_stand
    with pytest.raises(WbcError, match="no support polygon"):
        wbc.solve(q, ZERO, q, ZERO, ZERO, ("left",), np.zeros(2))


def test_stance_must_have_one_or_two_feet(robot, sole_half):
    """No stance foot (a flight phase) is not a problem this QP solves: WbcError."""
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    q = robot.q_stand
    with pytest.raises(WbcError, match="one or two stance feet"):
        wbc.solve(q, ZERO, q, ZERO, ZERO, (), np.zeros(2))
    with pytest.raises(RuntimeError):
        WholeBodyController(robot, sole_half).last_qp()


def test_gathered_frame_terms_are_pinocchios(robot, sole_half):
    """The sole Jacobians, classical accelerations and the base's angular Jacobian the
    kernel gathered from Pinocchio's arrays (views into its Data) equal Pinocchio's
    getters on a fresh Data at the same state, solve after solve, to rounding (1e-15 of
    the largest entry; see tests/test_qp_kernels.py for why not bit for bit)."""
    model = robot.pin_model
    data = model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    wbc = WholeBodyController(robot, sole_half)
    for seed in range(4):
        q, v, q_ref, swing, cop = moving_state(robot, seed)
        for stance, task in ((("left",), swing), (BOTH, None)):
            wbc.solve(q, v, q_ref, ZERO, ZERO, stance, cop if task else wbc_stand_cop(robot), task)
            ws = wbc.last_qp()
            pin.computeAllTerms(model, data, q, v)
            sides = [*stance, swing.side] if task else list(stance)
            slots = [0, 2] if task else [0, 1]
            for side, slot in zip(sides, slots, strict=True):
                fid = robot.sole_frame_ids[side]
                J = pin.getFrameJacobian(model, data, fid, lwa)
                np.testing.assert_allclose(ws.jacobians[slot], J, rtol=0, atol=1e-15 * abs(J).max())
                acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
                np.testing.assert_allclose(
                    ws.accelerations[slot], acc, rtol=0, atol=1e-15 * np.abs(acc).max()
                )
            J_base = pin.getJointJacobian(model, data, 1, lwa)[3:]
            np.testing.assert_allclose(
                ws.jacobians[3][3:], J_base, rtol=0, atol=1e-15 * np.abs(J_base).max()
            )


def wbc_stand_cop(robot) -> np.ndarray:
    """The midpoint of the two soles (2,) [m], inside the double-support polygon."""
    return 0.5 * sum(robot.sole_pose(robot.q_stand, s).translation[:2] for s in SIDES)


def test_solution_arrays_are_overwritten_by_the_next_solve_of_the_layout(robot, sole_half):
    """As documented: a solve returns the controller's arrays for its layout (stance feet,
    swing task or not); the next solve of that layout overwrites them, another layout's
    solve does not."""
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    q, v, q_ref, swing, cop = moving_state(robot, 0)
    first = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    kept = first.tau.copy()
    wbc.solve(robot.q_stand, ZERO, robot.q_stand, ZERO, ZERO, BOTH, wbc_stand_cop(robot))
    assert np.array_equal(first.tau, kept)
    q2, v2, q_ref2, swing2, cop2 = moving_state(robot, 1)
    second = wbc.solve(q2, v2, q_ref2, ZERO, ZERO, ("left",), cop2, swing2)
    assert second.tau is first.tau and not np.array_equal(first.tau, kept)


@pytest.mark.parametrize("seed", range(4))
def test_filtered_ldot_unfiltered_is_pinocchios_centroidal_rate(robot, sole_half, seed):
    """Unfiltered, the dL/dt the controller keeps for the next offset (A_g dv + dA_g v from
    computeAllTerms' centroidal map, in the kernel) equals Pinocchio's
    computeCentroidalMomentumTimeVariation on the solved dv to 1e-12 relative."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    wbc = WholeBodyController(robot, sole_half, lip_exact=True, ldot_filter=0.0)
    sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    _, _, ldot = centroidal(robot, q, v, sol.dv)
    kept = wbc.filtered_ldot
    np.testing.assert_allclose(kept, ldot, rtol=0.0, atol=1e-12 * np.abs(ldot).max())


# --------------------------------------------------------------------------- the model's limits


def capped(limits: JointLevelLimits, cap: np.ndarray) -> JointLevelLimits:
    """The limits with every motor's range cut to [-cap, cap] (12,) [N m]."""
    cap = np.minimum(cap, limits.torque_max)
    return dataclasses.replace(limits, torque_min=-cap, torque_max=cap)


@pytest.fixture(scope="module")
def scene_limits(mj_scene, robot) -> JointLevelLimits:
    """The scene's own limits (what the default controller reads)."""
    return joint_level_limits(mj_scene, robot)


def test_default_controller_uses_the_scene_limits(robot, sole_half, scene_limits):
    """Without limits given, the controller reads the MJCF's: the actuators' force range
    (mapped from MuJoCo's actuator order onto Pinocchio's joints) and mu_p = 0.7 x mu /
    sqrt(2) of the scene's sole-floor friction."""
    wbc = WholeBodyController(robot, sole_half, lip_exact=False)
    np.testing.assert_array_equal(wbc.limits.torque_max, scene_limits.torque_max)
    assert wbc.mu_pyramid == 0.7 * scene_limits.friction / np.sqrt(2.0)
    for i, name in enumerate(robot.joint_names):
        j = robot.pin_model.joints[robot.pin_model.getJointId(name)].idx_v - 6
        assert wbc.torque_max_pin[j] == scene_limits.torque_max[i]
        assert wbc.torque_min_pin[j] == scene_limits.torque_min[i]


@pytest.mark.parametrize("seed", range(3))
def test_binding_torque_limits_hold_with_the_cop_and_newton_euler(
    robot, sole_half, scene_limits, motors, seed
):
    """At a single-support state whose free solution needs up to |tau|max, with every
    range cut to 60 % of that: the torques stay in range and some sit on a bound, the CoP
    is still the command, the pyramid holds, RNEA on (dv, forces) needs no base wrench and
    gives the torques (less damping), the solution is quadprog's optimum of the same QP,
    and MuJoCo's motors deliver these torques unclipped."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    args = (q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    free = WholeBodyController(robot, sole_half, lip_exact=False).solve(*args)
    cap = np.full(12, 0.6 * np.abs(free.tau).max())
    wbc = WholeBodyController(robot, sole_half, lip_exact=False, limits=capped(scene_limits, cap))
    sol = wbc.solve(*args)
    assert np.all(np.abs(sol.tau) <= cap + 1e-6)
    assert wbc.torques_at_limit >= 1 and wbc.torque_limited == 1
    assert np.any(np.abs(np.abs(sol.tau) - cap) <= 1e-6)
    corners = corners_in_world(robot, q, ("left",), wbc)
    np.testing.assert_allclose(cop_of(sol.forces, corners), cop, atol=1e-6)
    f = sol.forces
    assert np.all(f[:, 2] >= -1e-3)
    assert np.all(np.abs(f[:, :2]) <= wbc.mu_pyramid * f[:, 2:3] + 1e-3)
    tau = rnea_with_forces(robot, q, v, sol.dv, f, corners, ("left",))
    np.testing.assert_allclose(tau[:6], 0.0, atol=1e-5)
    damping = np.asarray(robot.pin_model.damping)[robot.pin_idx_v]
    expected = tau[robot.pin_idx_v] + damping * v[robot.pin_idx_v]
    np.testing.assert_allclose(sol.tau, expected, atol=1e-8)
    qp = wbc.last_qp()
    np.testing.assert_allclose(qp.x, quadprog_optimum(qp), atol=1e-8 * np.abs(qp.x).max())
    assert np.count_nonzero(qp.torque_states) >= 1
    # MuJoCo, with the motors cut to the same range, applies exactly these torques
    m = copy.deepcopy(motors)
    m.actuator_ctrlrange[:] = np.column_stack([-cap, cap])
    m.actuator_forcerange[:] = np.column_stack([-cap, cap])
    d = mujoco.MjData(m)
    d.qpos[:] = robot.q_pin_to_mj(q)
    d.qvel[:] = robot.v_pin_to_mj(v, q)
    d.ctrl[:] = sol.tau
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, sol.tau, atol=1e-6)


def test_torque_limits_far_too_tight_still_solve_with_the_cop_held(robot, sole_half, scene_limits):
    """With every motor cut to 5 N m (the robot cannot carry itself) the QP is still
    feasible and solved: torques in range, the CoP at the command, the pyramid held; the
    tasks give way (the feet carry far less than the weight: the robot sags)."""
    q, v, q_ref, swing, cop = moving_state(robot, 0)
    cap = np.full(12, 5.0)
    wbc = WholeBodyController(robot, sole_half, lip_exact=False, limits=capped(scene_limits, cap))
    sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    assert np.all(np.abs(sol.tau) <= cap + 1e-6)
    corners = corners_in_world(robot, q, ("left",), wbc)
    np.testing.assert_allclose(cop_of(sol.forces, corners), cop, atol=1e-6)
    assert np.all(np.abs(sol.forces[:, :2]) <= wbc.mu_pyramid * sol.forces[:, 2:3] + 1e-3)
    assert 0.0 < sol.forces[:, 2].sum() < 0.5 * robot.total_mass * G


def test_stale_torque_guess_gives_the_optimum(robot, sole_half, scene_limits):
    """With binding limits, a controller whose remembered torque states are wrong (all
    free, all at the upper bound) returns the same solution as a fresh one."""
    q, v, q_ref, swing, cop = moving_state(robot, 1)
    args = (q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    limits = capped(scene_limits, np.full(12, 30.0))
    fresh = WholeBodyController(robot, sole_half, lip_exact=False, limits=limits).solve(*args)
    for stale in (0, 1):
        wbc = WholeBodyController(robot, sole_half, lip_exact=False, limits=limits)
        wbc.solve(*args)
        wbc.guess_active_set(torque_state=stale)
        sol = wbc.solve(*args)
        np.testing.assert_allclose(sol.tau, fresh.tau, atol=1e-7)
        np.testing.assert_allclose(sol.forces, fresh.forces, atol=1e-7)


def test_friction_bound_follows_the_model(robot, sole_half, mj_scene):
    """A scene with sole-floor friction 0.2 gives mu_p = 0.7 x 0.2 / sqrt(2); at a state
    whose free solution leans on the scene's friction harder than that, every corner's
    |f_x|, |f_y| <= mu_p f_z holds and some corner sits on the bound."""
    m = copy.deepcopy(mj_scene)
    m.geom_friction[:, 0] = 0.2
    limits = joint_level_limits(m, robot)
    assert limits.friction == 0.2
    q, v, q_ref, swing, cop = moving_state(robot, 0)
    args = (q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    wbc = WholeBodyController(robot, sole_half, lip_exact=False, limits=limits)
    assert wbc.mu_pyramid == pytest.approx(0.7 * 0.2 / np.sqrt(2.0), rel=1e-15)
    free = WholeBodyController(robot, sole_half, lip_exact=False).solve(*args).forces
    assert np.any(np.abs(free[:, :2]) > 1.5 * wbc.mu_pyramid * free[:, 2:3])
    f = wbc.solve(*args).forces
    ratio = np.abs(f[:, :2]) / f[:, 2:3]
    assert np.all(ratio <= wbc.mu_pyramid + 1e-9)
    assert np.any(ratio >= wbc.mu_pyramid - 1e-9)


def test_friction_safety_scales_the_pyramid(robot, sole_half, scene_limits):
    """WbcGains.friction_safety scales the model's pyramid; outside (0, 1] it is refused."""
    wbc = WholeBodyController(robot, sole_half, WbcGains(friction_safety=1.0), limits=scene_limits)
    assert wbc.mu_pyramid == scene_limits.pyramid_friction
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="friction_safety"):
            WholeBodyController(robot, sole_half, WbcGains(friction_safety=bad))


@pytest.mark.parametrize("dt", [1e-3, 5e-4, 2.5e-4])
def test_ldot_filter_response_is_a_time_not_a_tick_count(robot, sole_half, dt):
    """The dL/dt low-pass filter, fed a constant dL/dt for one and for three time constants
    (10 ms: 10, 20, 40 ticks), has reached 1 - exp(-t / 10 ms) of it (1e-12) at every tick
    length: its response is a function of time, not of the tick count."""
    q, v, q_ref, swing, cop = moving_state(robot, 0)
    wbc = WholeBodyController(robot, sole_half, lip_exact=True, dt=dt, ldot_filter=0.01)
    sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    _, _, ldot = centroidal(robot, q, v, sol.dv)
    dv = sol.dv.copy()
    wbc.filtered_ldot[:] = 0.0
    ticks = round(0.01 / dt)
    for periods in (1, 3):
        for _ in range(ticks if periods == 1 else 2 * ticks):
            kern.filter_ldot(wbc._constants.array, wbc.data.Ag, wbc.data.dAg, dv, v)
        reached = wbc.filtered_ldot / ldot
        np.testing.assert_allclose(reached, 1.0 - np.exp(-periods), rtol=1e-12)


def test_bad_dt_and_filter_are_refused(robot, sole_half):
    """A non-positive tick or a negative filter time constant is a ValueError."""
    with pytest.raises(ValueError, match="dt"):
        WholeBodyController(robot, sole_half, dt=0.0)
    with pytest.raises(ValueError, match="ldot_filter"):
        WholeBodyController(robot, sole_half, ldot_filter=-1.0)


def test_pinocchio_views_follow_pinocchios_updates(robot, sole_half):
    """The arrays the QP kernel is passed are views into the controller's pin.Data: after
    a Pinocchio pass at another state they hold that state's M, nle, Jacobians, placements
    and joint motions (Pinocchio rewrites them in place, never reallocates)."""
    wbc = WholeBodyController(robot, sole_half)
    model, data = wbc.model, wbc.data
    arrays = wbc._pin
    rng = np.random.default_rng(5)
    for _ in range(3):
        lower = np.r_[-np.ones(7), model.lowerPositionLimit[7:]]
        q = pin.randomConfiguration(model, lower, np.r_[np.ones(7), model.upperPositionLimit[7:]])
        v = rng.normal(0.0, 1.0, model.nv)
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        fresh = pin.Data(model)
        pin.computeAllTerms(model, fresh, q, v)
        pin.updateFramePlacements(model, fresh)
        assert np.array_equal(arrays.M, fresh.M) and np.array_equal(arrays.nle, fresh.nle)
        assert np.array_equal(arrays.J, fresh.J) and np.array_equal(arrays.Ag, fresh.Ag)
        assert np.array_equal(arrays.dAg, fresh.dAg)
        assert np.array_equal(arrays.R_base, fresh.oMi[1].rotation)
        left = robot.sole_frame_ids["left"]
        joint = model.frames[left].parentJoint
        assert np.array_equal(arrays.p_left, fresh.oMf[left].translation)
        assert np.array_equal(arrays.v_left_joint, fresh.v[joint].vector)
        assert np.array_equal(arrays.a_left_joint, fresh.a[joint].vector)


@pytest.mark.parametrize("seed", range(2))
def test_swing_height_and_trunk_yaw_rows_have_weights_of_their_own(robot, sole_half, seed):
    """WbcGains.swing_height_weight and trunk_yaw_weight: against a controller whose swing
    and trunk rows all have the common weight, the cost differs by exactly the two rows,
    rebuilt here from Pinocchio (the swing sole's vertical task with its PD target, the
    base's rotation about the world vertical with its own)."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    base = WbcGains()
    uniform = dataclasses.replace(
        base, swing_height_weight=base.swing_weight, trunk_yaw_weight=base.trunk_weight
    )
    assert base.swing_height_weight != base.swing_weight
    assert base.trunk_yaw_weight != base.trunk_weight
    qps = []
    for gains in (uniform, base):
        wbc = WholeBodyController(robot, sole_half, gains, lip_exact=False)
        wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
        qps.append(wbc.last_qp())
    model = robot.pin_model
    data = model.createData()
    pin.forwardKinematics(model, data, q, v, np.zeros(18))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    fid = robot.sole_frame_ids["right"]
    J_sw = pin.getFrameJacobian(model, data, fid, lwa)
    vel = pin.getFrameVelocity(model, data, fid, lwa).linear
    acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa).linear
    p = data.oMf[fid].translation
    k = base
    t_z = (
        swing.acceleration[2]
        + k.task_kp * (swing.position[2] - p[2])
        + k.task_kd * (swing.velocity[2] - vel[2])
        - acc[2]
    )
    J_b = pin.getJointJacobian(model, data, 1, lwa)
    R_b = data.oMi[1].rotation
    w_yaw = (R_b @ v[3:6])[2]
    t_yaw = -k.task_kp * pin.log3(R_b)[2] - k.task_kd * w_yaw
    dh, dy = k.swing_height_weight - k.swing_weight, k.trunk_yaw_weight - k.trunk_weight
    nv = 18
    H_diff = qps[1].H[:nv, :nv] - qps[0].H[:nv, :nv]
    g_diff = qps[1].g[:nv] - qps[0].g[:nv]
    np.testing.assert_allclose(
        H_diff, dh * np.outer(J_sw[2], J_sw[2]) + dy * np.outer(J_b[5], J_b[5]), atol=1e-8
    )
    np.testing.assert_allclose(g_diff, -dh * J_sw[2] * t_z - dy * J_b[5] * t_yaw, atol=1e-7)
    # the rest of each QP is the same
    np.testing.assert_array_equal(qps[1].H[nv:], qps[0].H[nv:])
    np.testing.assert_array_equal(qps[1].A, qps[0].A)


# --------------------------------------------------------------------------- CMP strategy


@pytest.mark.parametrize("seed", range(3))
def test_cmp_strategy_asks_for_the_angular_momentum_rate_the_cmp_needs(robot, sole_half, seed):
    """``want_cmp(r)`` with the momentum task on: the solved motion's dL/dt (Pinocchio's
    centroidal dynamics of the returned dv, not the kernel's own sums) moves towards
    F_z (-r_y, r_x, 0), so the CMP, CoP + (dL_y, -dL_x) / F_z, moves towards CoP + r;
    the CoP itself stays at the command (a hard equality)."""
    from biped_dcm.robot.wbc import CMP_WEIGHT

    q, v, q_ref, swing, cop = moving_state(robot, seed)
    plain = WholeBodyController(robot, sole_half, lip_exact=False)
    cmp_ = WholeBodyController(
        robot, sole_half, WbcGains(momentum_weight=CMP_WEIGHT), lip_exact=False
    )
    r = np.array([0.03, -0.02])
    cmp_.want_cmp(r)
    weight = robot.total_mass * G
    wanted = weight * np.array([-r[1], r[0], 0.0])
    sols = {}
    for name, wbc in (("plain", plain), ("cmp", cmp_)):
        sol = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
        np.testing.assert_allclose(sol.cop, cop, atol=1e-6)
        _, _, ldot = centroidal(robot, q, v, sol.dv)
        fz = sol.forces[:, 2].sum()
        sols[name] = (ldot, sol.cop + np.array([ldot[1], -ldot[0]]) / fz)
    gap_plain = np.linalg.norm(sols["plain"][0][:2] - wanted[:2])
    gap_cmp = np.linalg.norm(sols["cmp"][0][:2] - wanted[:2])
    # A weighted wish among the posture, trunk and swing tasks of a moving state: it
    # closes 30-66 % of the gap on these three states (measured).
    assert gap_cmp < 0.75 * gap_plain, (sols, wanted)
    step = sols["cmp"][0][:2] - sols["plain"][0][:2]
    assert step @ (wanted[:2] - sols["plain"][0][:2]) > 0.0
    cmp_gap = np.linalg.norm(sols["cmp"][1] - (cop + r))
    assert cmp_gap < 0.75 * np.linalg.norm(sols["plain"][1] - (cop + r))


def test_cmp_strategy_caps_the_rate_and_none_asks_for_zero(robot, sole_half):
    """The wanted rate is capped at CMP_LDOT_MAX in magnitude; ``None`` asks dL/dt = 0."""
    from biped_dcm.robot.wbc import CMP_LDOT_MAX

    wbc = WholeBodyController(robot, sole_half, WbcGains(momentum_weight=1.0))
    wanted = wbc._constants.view.ldot_wanted
    wbc.want_cmp(np.array([1.0, 1.0]))
    assert np.linalg.norm(wanted) == pytest.approx(CMP_LDOT_MAX, rel=1e-12)
    np.testing.assert_allclose(wanted / np.linalg.norm(wanted), [-1, 1, 0] / np.sqrt(2))
    wbc.want_cmp(None)
    np.testing.assert_array_equal(wanted, 0.0)


@pytest.mark.parametrize(
    ("delivered", "share"), [(0.0, 0.0), (0.4, 0.4), (1.0, 1.0), (2.5, 1.0), (-1.0, 0.0)]
)
def test_lip_exact_offsets_all_but_the_wanted_rate_the_body_delivers(
    robot, sole_half, delivered, share
):
    """With the CMP strategy's rate wanted, the multibody offset of a solve is that of the
    filtered dL/dt less the part of the wanted rate it delivers: its share along the
    wanted rate, between none and all of it. A body that delivers none of the wanted rate
    leaves the CoP at the command (it is not pushed out towards the wanted ZMP in the
    body's stead); one that delivers all of it or more has the rest offset, as does a
    rate across the wanted one. Set up here: the filtered rate ``delivered`` times the
    wanted one plus one across it (x, y), the vertical force that of the solve before."""
    from biped_dcm.robot.wbc import CMP_WEIGHT

    q, v, q_ref, swing, cop = moving_state(robot, 0)
    wbc = WholeBodyController(
        robot, sole_half, WbcGains(momentum_weight=CMP_WEIGHT), lip_exact=True, ldot_filter=0.0
    )
    wbc.want_cmp(np.array([0.004, -0.003]))  # 1.3 N m: the CoP stays well inside the sole
    wanted = wbc._constants.view.ldot_wanted.copy()
    first = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    fz = first.forces[:, 2].sum()
    assert fz > 0.5 * robot.total_mass * G  # the offset's force is this solve's, not the floor
    across = np.array([-wanted[1], wanted[0], 0.7])
    ldot = delivered * wanted + across
    wbc.filtered_ldot[:] = ldot
    rest = ldot - share * wanted
    offset = np.array([-rest[1], rest[0]]) / fz
    second = wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, swing)
    np.testing.assert_allclose(second.cop, cop + offset, atol=1e-6)


@pytest.mark.parametrize("seed", range(2))
def test_a_settled_swing_is_weighed_as_its_height_row(robot, sole_half, seed):
    """A re-aimed swing whose horizontal motion is done (``SwingTask.settled``): the QP is
    exactly that of a controller whose whole swing task has the height row's weight; the
    next unsettled swing is back at the common weight (nothing carries over)."""
    q, v, q_ref, swing, cop = moving_state(robot, seed)
    settled = dataclasses.replace(swing, settled=True)
    base = WbcGains()
    heavy = dataclasses.replace(base, swing_weight=base.swing_height_weight)
    assert heavy.swing_weight != base.swing_weight

    def qp(gains, task, before=None):
        wbc = WholeBodyController(robot, sole_half, gains, lip_exact=False)
        if before is not None:
            wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, before)
        wbc.solve(q, v, q_ref, ZERO, ZERO, ("left",), cop, task)
        return wbc.last_qp()

    got, want = qp(base, settled), qp(heavy, swing)
    np.testing.assert_allclose(got.H, want.H, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got.g, want.g, rtol=1e-12, atol=1e-9)
    plain, again = qp(base, swing), qp(base, swing, before=settled)
    np.testing.assert_array_equal(again.H, plain.H)
    assert not np.allclose(plain.H, got.H)
