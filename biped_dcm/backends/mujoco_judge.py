"""MuJoCo's true state as the judge of a run: feet that slide, tip or drag, torques near
their limits, and what physically happened at a fall.

The controller never reads any of this; it only decides what a run's numbers mean.
Each tick, after ``mj_step2`` (positions, contacts and contact forces then all describe
the state at the tick's start), :meth:`PhysicalJudge.update` records:

- *slip*: a sole the gait has in stance and that carries load (more than
  :data:`LOADED_FORCE`) is expected to stay put. Its reference is where its centre was
  on the first such tick after it landed; the slip is the horizontal distance of the
  sole centre from there (a spin about some point of the sole moves the centre too).
- *tilt*: the angle of a loaded sole's normal from vertical (rocking on an edge).
- *swing contact*: the ground's vertical force on a foot the gait has swinging, summed
  times ``dt`` from its lift-off until it lands: the impulse a foot that should be in
  the air has taken from the ground in its current swing (it restarts at every
  lift-off). It lands, for the judge, on the first tick late in its swing (past
  :data:`~biped_dcm.backends.mujoco_phase.EARLY_TOUCHDOWN_FRACTION` of it) on which
  MuJoCo's vertical force on it passes
  :data:`~biped_dcm.backends.mujoco_phase.TOUCHDOWN_FORCE`: the support phase's own
  landing rule, on the truth instead of the sensors. The phase sees a landing a few
  ticks late (the sensors' latency, then a tick), and counting until then charged the
  first milliseconds of every landing's impact to the swing: 0.2-0.6 N s of the fast
  walk's ~0.3-0.7 per swing at the position joint level, 1.1 N s of a hurried step.
- *torque ratio*: the largest ``|tau| / limit`` of the torques the joint level asked
  for (MuJoCo clips anything beyond the motor's force range).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from biped_dcm.backends.base import Measurement
from biped_dcm.backends.mujoco_phase import TOUCHDOWN_FORCE
from biped_dcm.robot import truth_kernels
from biped_dcm.robot.model import SIDES
from biped_dcm.support import SupportPolygon, convex_polygon, sole_corners

#: Fall criteria.
PELVIS_MIN_HEIGHT = 0.55  # [m]; standing: 0.90
TRUNK_MAX_TILT = 0.6  # [rad]
LOW_BODY_HEIGHT = 0.05  # [m] a knee or hip lower than this is on the floor
#: A sole carries load above this vertical force [N] (the touch-down threshold).
LOADED_FORCE = 30.0
#: At a fall: a joint this close to an end of its range is at its limit [rad].
JOINT_LIMIT_MARGIN = 0.02
#: At a fall: a loaded or stance sole tilted more than this is tipping [rad].
TIPPING_TILT = 0.1
#: At a fall: the COM ground projection this far outside the support is outside [m].
OUTSIDE_MARGIN = 0.01


_SIDE_INDEX = {side: i for i, side in enumerate(SIDES)}


class PhysicalJudge:
    """Per-tick physical judgement of the robot's feet and motors (see the module doc).

    Args:
        model: the scene.
        sole_site: the sole-centre site id of each side.
        sole_half: (half length, half width) of a sole [m].
        dt: the tick [s].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        sole_site: dict[str, int],
        sole_half: tuple[float, float],
        dt: float,
    ) -> None:
        self.model = model
        self.sites = [sole_site[s] for s in SIDES]
        self.sole_half = sole_half
        self.dt = dt
        self._reset()
        self._sites = np.array(self.sites, dtype=np.int64)
        self._stance_flags: dict[tuple[str, ...], np.ndarray] = {}
        self._out = np.zeros(3)
        # 1 / limit of each motor's negative and positive torque (0: no limit that side).
        lo, hi = model.actuator_forcerange[:, 0], model.actuator_forcerange[:, 1]
        self._inv_lo = np.array([-1.0 / x if x < 0 else 0.0 for x in lo.tolist()])
        self._inv_hi = np.array([1.0 / x if x > 0 else 0.0 for x in hi.tolist()])
        # Compile (or load from the cache) now, not at the first tick; then start afresh.
        self.update(mujoco.MjData(model), SIDES, np.zeros(2), np.zeros(model.nu))
        self._reset()
        # Limited hinge joints: (name, qpos address, low, high).
        self._joints = [
            (model.joint(j).name, int(model.jnt_qposadr[j]), *map(float, model.jnt_range[j]))
            for j in range(model.njnt)
            if model.jnt_limited[j] and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        ]

    def _reset(self) -> None:
        """The judge's state: each stance sole's slip reference (x, y) and whether it has
        one, each foot's impulse of its current swing [N s], the largest torque ratio, and
        the per-tick judgements."""
        self._ref = np.zeros((2, 2))
        self._has_ref = np.zeros(2, dtype=np.bool_)
        self._swing_sum = np.zeros(2)
        self._landed = np.zeros(2, dtype=np.bool_)  # out of stance, but landed
        self._ratio = np.zeros(1)
        #: Per tick: largest slip [m], largest loaded-sole tilt [rad], largest impulse a
        #: foot has taken in its current swing [N s].
        self.slip: list[float] = []
        self.tilt: list[float] = []
        self.swing_impulse: list[float] = []

    def update(
        self, d: mujoco.MjData, stance: tuple[str, ...], foot_fz, tau, late: str | None = None
    ) -> None:
        """Judge the tick just stepped: ``stance`` the gait's stance feet, ``foot_fz`` (2,)
        [N] the soles' true vertical forces, ``tau`` the torques asked of the motors [N m],
        ``late`` the swing foot if it is late in its swing
        (:func:`~biped_dcm.backends.mujoco_phase.late_in_swing`), where a load is a
        landing (compiled: :func:`biped_dcm.robot.truth_kernels.judge_feet`)."""
        flags = self._stance_flags.get(stance)
        if flags is None:
            flags = self._stance_flags[stance] = np.array([s in stance for s in SIDES])
        out = self._out
        truth_kernels.judge_feet(
            d.site_xpos, d.site_xmat, self._sites, flags, _SIDE_INDEX.get(late, -1),
            self._landed, foot_fz, LOADED_FORCE, TOUCHDOWN_FORCE, self.dt, self._ref,
            self._has_ref, self._swing_sum, np.asarray(tau, dtype=float), self._inv_lo,
            self._inv_hi, self._ratio, out,
        )  # fmt: skip
        slip, tilt, swing = out.tolist()
        self.slip.append(slip)
        self.tilt.append(tilt)
        self.swing_impulse.append(swing)

    @property
    def torque_ratio_max(self) -> float:
        """The largest ``|tau| / limit`` asked so far."""
        return float(self._ratio[0])

    def metrics(self) -> dict:
        """The run's ``stance_slip_max``, ``foot_tilt_max``, ``swing_contact_impulse`` and
        ``torque_limit_ratio_max``."""
        return {
            "stance_slip_max": max(self.slip, default=0.0),
            "foot_tilt_max": max(self.tilt, default=0.0),
            "swing_contact_impulse": max(self.swing_impulse, default=0.0),
            "torque_limit_ratio_max": self.torque_ratio_max,
        }

    def series(self) -> dict[str, np.ndarray]:
        """The per-tick judgements ``(ticks,)``: ``stance_slip`` [m], ``foot_tilt`` [rad],
        ``swing_impulse`` [N s] (the current swing's, so far)."""
        return {
            "stance_slip": np.array(self.slip),
            "foot_tilt": np.array(self.tilt),
            "swing_impulse": np.array(self.swing_impulse),
        }

    # ------------------------------------------------------------------ falls
    def diagnose(
        self, d: mujoco.MjData, stance: tuple[str, ...], foot_fz, com_xy
    ) -> list[tuple[str, str]]:
        """What is physically wrong right now: ``(cause, text)`` pairs, the likeliest
        first. Causes: ``sole_tipping``, ``com_outside_support``, ``no_support``,
        ``joint_limit``."""
        found = []
        xpos, xmat = d.site_xpos, d.site_xmat
        tipping = []
        loaded_poly = []
        for i, side in enumerate(SIDES):
            site = self.sites[i]
            fz = float(foot_fz[i])
            tilt = _tilt(xmat[site, 8])
            if (fz > LOADED_FORCE or side in stance) and tilt > TIPPING_TILT:
                tipping.append(f"{side} sole tilted {tilt:.2f} rad under {fz:.0f} N")
            if fz > LOADED_FORCE:
                rot = xmat[site].reshape(3, 3)
                yaw = math.atan2(rot[1, 0], rot[0, 0])
                loaded_poly.append(
                    sole_corners(xpos[site, :2], yaw, 2 * self.sole_half[0], 2 * self.sole_half[1])
                )
        if tipping:
            found.append(("sole_tipping", "sole tipping: " + ", ".join(tipping)))
        if loaded_poly:
            poly = SupportPolygon(convex_polygon(np.vstack(loaded_poly)))
            outside = float(np.max(poly.normals @ np.asarray(com_xy) - poly.offsets))
            if outside > OUTSIDE_MARGIN:
                found.append(
                    (
                        "com_outside_support",
                        f"COM {1000 * outside:.0f} mm outside the loaded soles' support",
                    )
                )
        else:
            found.append(("no_support", "no sole carries load"))
        at_limit = []
        for name, adr, lo, hi in self._joints:
            q = float(d.qpos[adr])
            if q <= lo + JOINT_LIMIT_MARGIN or q >= hi - JOINT_LIMIT_MARGIN:
                end = lo if q - lo < hi - q else hi
                at_limit.append(f"{name} at {q:.2f} rad (limit {end:g})")
        if at_limit:
            found.append(("joint_limit", "joint at its limit: " + ", ".join(at_limit)))
        return found


class FallCriteria:
    """When the robot counts as fallen, judged from MuJoCo's true state: the pelvis below
    :data:`PELVIS_MIN_HEIGHT`, the trunk tilted more than :data:`TRUNK_MAX_TILT`, or a
    thigh or shank lower than :data:`LOW_BODY_HEIGHT`."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.pelvis = model.body("pelvis").id
        self._low_bodies = [model.body(f"{s}_{b}").id for s in SIDES for b in ("shank", "thigh")]
        self._cos_max_tilt = math.cos(TRUNK_MAX_TILT) + 1e-12  # a little above: acos decides

    def check(self, d: mujoco.MjData) -> tuple[str, str] | None:
        """``(cause, reason)`` of a fall now (cause ``pelvis_low``, ``trunk_tilt`` or
        ``body_on_floor``), or ``None``."""
        xpos = d.xpos
        z = float(xpos[self.pelvis, 2])
        if z < PELVIS_MIN_HEIGHT:
            return "pelvis_low", f"pelvis at {z:.3f} m, below {PELVIS_MIN_HEIGHT} m"
        # The pelvis z axis's world z is cos(tilt): tilted past the bound when below cos.
        if float(d.xmat[self.pelvis, 8]) < self._cos_max_tilt:
            tilt = math.acos(max(-1.0, min(1.0, float(d.xmat[self.pelvis, 8]))))
            if tilt > TRUNK_MAX_TILT:
                return "trunk_tilt", f"trunk tilted {tilt:.2f} rad (more than {TRUNK_MAX_TILT} rad)"
        for b in self._low_bodies:
            if xpos[b, 2] < LOW_BODY_HEIGHT:
                return "body_on_floor", f"{self.model.body(b).name} on the floor"
        return None


def true_state(
    model: mujoco.MjModel, data: mujoco.MjData, pelvis: int, omega: float, t: float, cop
) -> tuple[Measurement, np.ndarray]:
    """MuJoCo's whole-body COM and its velocity (the pelvis subtree's), the DCM from them
    and the soles' CoP ``cop`` as a :class:`~biped_dcm.backends.base.Measurement` at time
    ``t``, and the pelvis quaternion (w x y z, normalised as the state conversion does):
    the truth a run is judged on (calls ``mj_subtreeVel``)."""
    mujoco.mj_subtreeVel(model, data)
    com, vel = data.subtree_com[pelvis].copy(), data.subtree_linvel[pelvis].copy()
    (cx, cy, _), (vx, vy, _), w = com.tolist(), vel.tolist(), omega
    true_dcm = np.array((cx + vx / w, cy + vy / w))  # floats: c + c' / omega
    quat = data.qpos[3:7].copy()
    mujoco.mju_normalize4(quat)
    return Measurement(t, com, vel, true_dcm, cop), quat


def _tilt(normal_z: float) -> float:
    """Angle [rad] of a frame's z axis from vertical, from its world z component."""
    return math.acos(max(-1.0, min(1.0, float(normal_z))))
