"""MuJoCo's true state as the judge: slip, tilt, swing contact, torque ratio, fall causes.

The judge is fed hand-made states of the robot (the ``stand`` keyframe moved, turned or
bent by known amounts) so every figure it reports has a value known in advance.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from biped_dcm.backends.mujoco_judge import LOADED_FORCE, PhysicalJudge
from biped_dcm.backends.mujoco_phase import TOUCHDOWN_FORCE
from biped_dcm.robot.model import SIDES

DT = 0.001
BOTH = ("left", "right")
LOADED = np.array([130.0, 130.0])  # [N] each sole


@pytest.fixture
def stand(mj_scene):
    """A fresh MjData in the ``stand`` keyframe and a judge of the scene."""
    d = mujoco.MjData(mj_scene)
    mujoco.mj_resetDataKeyframe(mj_scene, d, mj_scene.key("stand").id)
    mujoco.mj_forward(mj_scene, d)
    sites = {s: mj_scene.site(f"{s}_sole").id for s in SIDES}
    half = mj_scene.geom_size[mj_scene.geom("left_sole_box").id][:2]
    return d, PhysicalJudge(mj_scene, sites, (float(half[0]), float(half[1])), DT)


def _turn_base(m, d, axis: np.ndarray, angle: float) -> None:
    """Rotate the floating base (so the whole robot) by ``angle`` about ``axis``."""
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, axis, angle)
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, q, d.qpos[3:7].copy())
    d.qpos[3:7] = out
    mujoco.mj_forward(m, d)


def test_slip_is_the_sole_centre_drift_since_the_first_loaded_stance_tick(mj_scene, stand):
    """Moving the whole robot 3 mm along x and 4 mm along y reads a 5 mm slip on the
    loaded stance soles; a swinging or unloaded foot's motion is no slip, and a foot that
    lifts off starts from its new place when it is loaded again."""
    d, judge = stand
    tau = np.zeros(mj_scene.nu)
    judge.update(d, BOTH, LOADED, tau)
    assert judge.slip[-1] == 0.0
    d.qpos[0] += 0.003
    d.qpos[1] += 0.004
    mujoco.mj_forward(mj_scene, d)
    judge.update(d, BOTH, LOADED, tau)
    assert judge.slip[-1] == pytest.approx(0.005, abs=1e-9)
    judge.update(d, BOTH, np.array([LOADED_FORCE / 2, LOADED_FORCE / 2]), tau)
    assert judge.slip[-1] == 0.0  # unloaded: not judged
    judge.update(d, ("left",), LOADED, tau)  # the right foot swings: its reference goes
    d.qpos[0] += 0.01
    mujoco.mj_forward(mj_scene, d)
    judge.update(d, BOTH, np.array([130.0, 0.0]), tau)  # left keeps its reference
    assert judge.slip[-1] == pytest.approx(math.hypot(0.013, 0.004), abs=1e-9)
    judge.update(d, BOTH, LOADED, tau)  # right: first loaded stance tick, reference here
    assert judge.metrics()["stance_slip_max"] == pytest.approx(math.hypot(0.013, 0.004))


def test_tilt_is_the_loaded_soles_angle_from_level(mj_scene, stand):
    """Turning the robot 0.07 rad about x reads 0.07 rad on a loaded sole, 0 on soles
    carrying nothing."""
    d, judge = stand
    tau = np.zeros(mj_scene.nu)
    _turn_base(mj_scene, d, np.array([1.0, 0.0, 0.0]), 0.07)
    judge.update(d, BOTH, np.zeros(2), tau)
    assert judge.tilt[-1] == 0.0
    judge.update(d, BOTH, np.array([0.0, 100.0]), tau)
    assert judge.tilt[-1] == pytest.approx(0.07, abs=1e-9)
    assert judge.metrics()["foot_tilt_max"] == pytest.approx(0.07, abs=1e-9)


def test_swing_contact_impulse_integrates_the_force_on_the_swinging_foot(mj_scene, stand):
    """50 N on the swinging foot for 10 ticks is 0.5 N s in that swing; force on a stance
    foot is none; the next swing starts from zero, and the metric is the larger swing."""
    d, judge = stand
    tau = np.zeros(mj_scene.nu)
    for _ in range(10):
        judge.update(d, ("left",), np.array([200.0, 50.0]), tau)
    assert judge.swing_impulse[-1] == pytest.approx(0.5, rel=1e-12)
    judge.update(d, BOTH, np.array([200.0, 50.0]), tau)
    assert judge.swing_impulse[-1] == 0.0
    for _ in range(4):
        judge.update(d, ("left",), np.array([200.0, 50.0]), tau)
    assert judge.swing_impulse[-1] == pytest.approx(0.2, rel=1e-12)
    assert judge.metrics()["swing_contact_impulse"] == pytest.approx(0.5, rel=1e-12)


def test_a_landing_ends_the_swing_where_mujoco_sees_it_not_where_the_gait_does(mj_scene, stand):
    """Late in its swing, the first tick with more than TOUCHDOWN_FORCE on the swinging
    foot is its landing: the ticks until the gait has it in stance (the sensors' latency)
    add nothing, bounces included; a lighter load late in the swing, or any load earlier
    in it, is still swing contact."""
    d, judge = stand
    tau = np.zeros(mj_scene.nu)
    light, heavy = np.array([200.0, 20.0]), np.array([200.0, 400.0])
    for _ in range(5):
        judge.update(d, ("left",), heavy, tau)  # early in the swing: counted
    assert judge.swing_impulse[-1] == pytest.approx(2.0, rel=1e-12)
    judge.update(d, BOTH, heavy, tau)
    for _ in range(3):
        judge.update(d, ("left",), light, tau, late="right")  # grazing, late: counted
    assert judge.swing_impulse[-1] == pytest.approx(0.06, rel=1e-12)
    assert TOUCHDOWN_FORCE < heavy[1]
    for fz in (heavy, heavy, np.array([200.0, 0.0]), heavy):  # lands, bounces, lands
        judge.update(d, ("left",), fz, tau, late="right")
        assert judge.swing_impulse[-1] == pytest.approx(0.06, rel=1e-12)
    judge.update(d, BOTH, heavy, tau)  # the gait sees it: stance
    judge.update(d, ("left",), heavy, tau)  # the next swing: counted again from zero
    assert judge.swing_impulse[-1] == pytest.approx(0.4, rel=1e-12)
    assert judge.metrics()["swing_contact_impulse"] == pytest.approx(2.0, rel=1e-12)


def test_torque_ratio_is_the_largest_torque_over_its_motor_limit(mj_scene, stand):
    """Half of every motor's limit reads 0.5; twice one motor's negative limit reads 2."""
    d, judge = stand
    lo, hi = mj_scene.actuator_forcerange[:, 0], mj_scene.actuator_forcerange[:, 1]
    judge.update(d, BOTH, LOADED, 0.5 * hi)
    assert judge.metrics()["torque_limit_ratio_max"] == pytest.approx(0.5)
    tau = np.zeros(mj_scene.nu)
    tau[3] = 2.0 * lo[3]
    judge.update(d, BOTH, LOADED, tau)
    assert judge.metrics()["torque_limit_ratio_max"] == pytest.approx(2.0)


def test_standing_upright_shows_nothing_wrong(stand):
    """The stand keyframe, COM over the feet: no physical cause of a fall."""
    d, judge = stand
    com = d.subtree_com[1, :2]
    assert judge.diagnose(d, BOTH, LOADED, com) == []


def test_a_tipped_sole_is_sole_tipping(mj_scene, stand):
    """The robot turned 0.2 rad about y: its loaded soles are tipping."""
    d, judge = stand
    _turn_base(mj_scene, d, np.array([0.0, 1.0, 0.0]), 0.2)
    found = judge.diagnose(d, BOTH, LOADED, d.subtree_com[1, :2])
    assert found[0][0] == "sole_tipping" and "0.20 rad" in found[0][1]


def test_a_com_beyond_the_loaded_soles_is_outside_the_support(stand):
    """The COM 0.2 m ahead of the soles' centre: 0.09 m beyond their toes (0.11 m half
    length); only the left sole loaded and the COM between the feet: outside too."""
    d, judge = stand
    mid = 0.5 * (d.site("left_sole").xpos[:2] + d.site("right_sole").xpos[:2])
    found = dict(judge.diagnose(d, BOTH, LOADED, mid + [0.2, 0.0]))
    assert "com_outside_support" in found and "90 mm" in found["com_outside_support"]
    found = dict(judge.diagnose(d, BOTH, np.array([130.0, 0.0]), mid))
    assert "com_outside_support" in found
    assert "no_support" in dict(judge.diagnose(d, BOTH, np.zeros(2), mid))


def test_a_joint_at_the_end_of_its_range_is_a_joint_limit(mj_scene, stand):
    """The left knee straightened to its range's end (0 rad) is named at its limit."""
    d, judge = stand
    knee = mj_scene.joint("left_knee")
    lo = float(mj_scene.jnt_range[knee.id, 0])
    d.qpos[mj_scene.jnt_qposadr[knee.id]] = lo
    mujoco.mj_forward(mj_scene, d)
    found = dict(judge.diagnose(d, BOTH, LOADED, d.subtree_com[1, :2]))
    assert "left_knee" in found["joint_limit"]


def test_sole_clearance_skips_only_ticks_that_cannot_lower_its_minimum(
    mj_scene, stand, monkeypatch
):
    """The clearance's shortcut (no distance query while the soles' centres are too far
    apart to beat the minimum so far) gives the minimum MuJoCo's own distance gives on
    every tick: the left foot swung out and back across the right sole's side, closer and
    farther, on a hand-made sequence of poses."""
    from biped_dcm.backends import mujoco_stepping
    from biped_dcm.backends.mujoco_stepping import CLEARANCE_RANGE, SoleClearance

    queried, distance = [], mujoco.mj_geomDistance

    def counted(*args):
        queried.append(1)
        return distance(*args)

    monkeypatch.setattr(mujoco_stepping.mujoco, "mj_geomDistance", counted)
    d, _ = stand
    geoms = tuple(mj_scene.geom(f"{s}_sole_box").id for s in SIDES)
    clearance = SoleClearance(mj_scene, geoms)
    left_hip = mj_scene.joint("left_hip_roll").qposadr[0]
    fromto, exact = np.zeros(6), []
    for roll in (0.0, 0.3, -0.05, 0.2, -0.12, 0.1, -0.12, 0.0):
        d.qpos[left_hip] = roll
        mujoco.mj_forward(mj_scene, d)
        clearance.update(d)
        exact.append(distance(mj_scene, d, *geoms, CLEARANCE_RANGE, fromto))
    assert clearance.metrics()["sole_clearance_min"] == min(exact)
    assert min(exact) < exact[0]  # the poses do bring the soles closer than side by side
    assert 0 < len(queried) < len(exact)  # and some ticks took the shortcut


def test_box_gap_bound_never_exceeds_mujocos_distance(mj_scene, stand):
    """The clearance's lower bound against MuJoCo's own box-box distance, on random poses of
    the left leg (the soles apart, close and crossing): never above it, and close to it
    when the soles are side by side (the bound is what lets most ticks skip the query)."""
    from biped_dcm.backends.mujoco_stepping import CLEARANCE_RANGE
    from biped_dcm.robot.truth_kernels import box_gap_bound

    d, _ = stand
    geoms = tuple(mj_scene.geom(f"{s}_sole_box").id for s in SIDES)
    fromto = np.zeros(6)
    adr = [mj_scene.joint(f"left_{j}").qposadr[0] for j in ("hip_roll", "hip_pitch", "knee")]
    rng = np.random.default_rng(3)
    q0 = d.qpos.copy()
    slack = []
    for _ in range(200):
        d.qpos[:] = q0
        d.qpos[adr] += rng.uniform(-0.4, 0.4, 3)
        mujoco.mj_forward(mj_scene, d)
        exact = mujoco.mj_geomDistance(mj_scene, d, *geoms, CLEARANCE_RANGE, fromto)
        bound = box_gap_bound(d.geom_xpos, d.geom_xmat, mj_scene.geom_size, *geoms)
        assert bound <= exact + 1e-9
        slack.append(exact - bound)
    d.qpos[:] = q0
    mujoco.mj_forward(mj_scene, d)
    exact = mujoco.mj_geomDistance(mj_scene, d, *geoms, CLEARANCE_RANGE, fromto)
    bound = box_gap_bound(d.geom_xpos, d.geom_xmat, mj_scene.geom_size, *geoms)
    assert exact - bound < 0.005  # standing: soles side by side, the bound nearly exact
