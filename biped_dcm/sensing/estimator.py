"""State estimators: the floating base, the COM and the DCM the controller closes its loop on.

Both estimators have one interface (:class:`~biped_dcm.sensing.state.Estimator`):
``reset(data)`` once with the robot standing still at the start, then ``update(t, data)``
every tick, which returns a :class:`~biped_dcm.sensing.state.StateEstimate`.

* :class:`~biped_dcm.sensing.state.GroundTruthEstimator` reads MuJoCo's state
  (positions, velocities, the contacts): the perfect sensor, for comparison.
* :class:`KinematicInertialEstimator` (here; its numpy reference in
  :mod:`biped_dcm.sensing.estimator_reference`) reads only the robot's sensors through
  the sensor model (:mod:`biped_dcm.sensing.sensors`: noise, bias, quantisation, latency):

  1. *Loads and contacts*: each ankle force/torque reading, minus the foot's own weight,
     gives the ground reaction on that foot (vertical load, CoP on the sole). A foot is in
     contact once its load stays above ``CONTACT_ON`` for ``CONTACT_DEBOUNCE_ON`` seconds
     and leaves contact once it stays below ``CONTACT_OFF`` for ``CONTACT_DEBOUNCE_OFF``
     seconds (hysteresis and debouncing, in whole ticks).
  2. *Anchor*: the loaded sole is the anchor; when the other foot is in contact and
     carries ``ANCHOR_LOAD_RATIO`` times the anchor's load (or the anchor left contact),
     the anchor passes to it and its pose is frozen where the estimate puts it at that
     moment, level and on the floor height (flat floor).
  3. *Orientation*: the gyroscope (bias-corrected) is integrated; a Mahony-type
     complementary filter pulls the estimate towards the orientation the anchor leg's
     encoders give (the sole flat on the floor, with the anchor's frozen yaw) with gain
     ``KP_KINEMATIC`` [1/s], and, when no foot is in contact, towards the accelerometer's
     gravity direction with gain ``KP_ACCEL``. The same errors, integrated, estimate the
     gyroscope bias.
  4. *Base position*: anchor sole minus the base-to-sole kinematics rotated by the
     estimated orientation. *Base velocity*: the kinematic velocity of the same chain
     (the anchor at rest) fused with the integrated accelerometer,
     ``v <- a (v + (R f - g) dt) + (1 - a) v_kin``, ``a = exp(-dt / VELOCITY_FUSION_TAU)``.
  5. *COM and COM velocity* through Pinocchio from the estimated base and the encoders;
     DCM ``xi = c + c' / omega`` (horizontal).
  6. *Latency*: with ``predict = True`` the COM and its velocity are carried forward
     over the sensors' latency ``d`` by Newton's law with the sensed ground force
     (``c'' = F / m - g``; a push the sensors do not see is not in it), so that the
     estimate is of the present. The CoP and ground force count the feet loaded with
     more than ``COP_MIN_LOAD``.

The estimator's world frame is the simulator's: at ``reset`` it takes the robot's true
starting pose (where the robot was placed, as a real robot's odometry starts at its
initial feet); from then on it never reads MuJoCo's state.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from biped_dcm.lip import GRAVITY
from biped_dcm.robot import estimator_kernels as kernels
from biped_dcm.robot.estimator_kernels import OUT
from biped_dcm.robot.layout import Buffer
from biped_dcm.robot.model import SIDES, RobotModel, StateConverter
from biped_dcm.sensing.estimator_tuning import (  # importable from here too
    ANCHOR_LOAD_RATIO,
    CONTACT_DEBOUNCE_OFF,
    CONTACT_DEBOUNCE_ON,
    CONTACT_OFF,
    CONTACT_ON,
    COP_MIN_LOAD,
    KI_ACCEL,
    KI_KINEMATIC,
    KP_ACCEL,
    KP_KINEMATIC,
    VELOCITY_FUSION_TAU,
    debounce_ticks,
    fusion_weight,
    level_rotation,
)
from biped_dcm.sensing.sensors import SensorLayout, SensorModel
from biped_dcm.sensing.settings import SensingSpec
from biped_dcm.sensing.state import GroundTruthEstimator, StateEstimate, tilt_between

__all__ = [
    "GroundTruthEstimator",
    "KinematicInertialEstimator",
    "StateEstimate",
    "debounce_ticks",
    "fusion_weight",
    "tilt_between",
]


class KinematicInertialEstimator:
    """The kinematic-inertial observer (see the module doc), from the sensors only.

    Args:
        robot: the Pinocchio model (its own data is used, not ``robot.pin_data``).
        model: the MuJoCo model (for the sensors' addresses).
        spec: the ``[sensing]`` settings.
        dt: the tick [s].
        omega: the LIP's omega [1/s] of the DCM.
        predict: carry the COM and DCM forward over the sensors' latency.
        compiled: run the compiled kernel (:mod:`biped_dcm.robot.estimator_kernels`);
            ``False`` runs :func:`~biped_dcm.sensing.estimator_reference.reference_update`
            (numpy, slow, the same mathematics).
    """

    name = "kinematic_inertial"

    def __init__(
        self,
        robot: RobotModel,
        model: mujoco.MjModel,
        spec: SensingSpec,
        dt: float,
        omega: float,
        predict: bool = True,
        compiled: bool = True,
    ) -> None:
        self.robot = robot
        self.spec = spec
        self.dt = dt
        self.omega = omega
        self.layout = SensorLayout(model)
        self.sensors = SensorModel(self.layout, spec, dt)
        self.latency = self.sensors.delay * dt if predict else 0.0
        #: Contact debouncing in ticks (on, off) and the velocity fusion weight per tick.
        self._debounce = (
            debounce_ticks(CONTACT_DEBOUNCE_ON, dt),
            debounce_ticks(CONTACT_DEBOUNCE_OFF, dt),
        )
        self._fusion = fusion_weight(VELOCITY_FUSION_TAU, dt)
        pm = robot.pin_model
        self._pm = pm
        self._pd = pm.createData()
        self._q0 = robot.q_stand.copy()
        self._q0[0:7] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        self._v0 = np.zeros(pm.nv)
        self._idx_q = np.asarray(robot.pin_idx_q)
        self._idx_v = np.asarray(robot.pin_idx_v)
        self._ankle_joint = []
        self._sole_offset = []
        self._foot_com = []
        for side in SIDES:
            frame = pm.frames[robot.sole_frame_ids[side]]
            self._ankle_joint.append(frame.parentJoint)
            self._sole_offset.append(np.array(frame.placement.translation))
            self._foot_com.append(np.array(pm.inertias[frame.parentJoint].lever))
        self._foot_mass = float(pm.inertias[self._ankle_joint[0]].mass)
        self._mass = float(robot.total_mass)
        self._to_pin = StateConverter(robot)
        self._g = np.array((0.0, 0.0, GRAVITY))
        self.quat = np.array((1.0, 0.0, 0.0, 0.0))  # w x y z, MuJoCo's
        self.bias = np.zeros(3)
        self.vel = np.zeros(3)
        self.anchor = 0
        self.anchor_rot = np.eye(3)
        self.anchor_pos = np.zeros(3)
        self.floor_z = 0.0
        self.contact = [True, True]
        self._count = [0, 0]
        self.compiled = compiled
        self._last_q: np.ndarray | None = None
        self.reading: np.ndarray | None = None
        self._fk_data = pm.createData()
        self._setup_kernel()

    def _setup_kernel(self) -> None:
        """The kernel's state record, its settings, and the Pinocchio views it reads."""
        lay = self.layout
        self._buffer = Buffer(kernels.ESTIMATOR_STATE)
        st = self._buffer.view
        settings = {
            "dt": self.dt, "omega": self.omega, "latency": self.latency,
            "kp_kin": KP_KINEMATIC, "ki_kin": KI_KINEMATIC, "kp_acc": KP_ACCEL,
            "ki_acc": KI_ACCEL, "fusion": self._fusion, "contact_on": CONTACT_ON,
            "contact_off": CONTACT_OFF, "debounce_on": self._debounce[0],
            "debounce_off": self._debounce[1], "foot_mass": self._foot_mass,
            "gravity": GRAVITY, "mass": self._mass, "cop_min_load": COP_MIN_LOAD,
            "anchor_ratio": ANCHOR_LOAD_RATIO,
        }  # fmt: skip
        for name, value in settings.items():
            getattr(st, name)[...] = value
        st.sole_offset[:] = self._sole_offset
        st.foot_com[:] = self._foot_com
        self._st = st
        self._out = st.out
        # Pinocchio's joint order: the sensor indices of q[7:] and v[6:].
        order_q = np.argsort(self._idx_q)
        order_v = np.argsort(self._idx_v)
        if not (np.array_equal(np.sort(self._idx_q), np.arange(7, 19))
                and np.array_equal(np.sort(self._idx_v), np.arange(6, 18))):  # fmt: skip
            raise ValueError("the joints are not q[7:19] / v[6:18] of the Pinocchio model")
        self._index = np.concatenate(
            [np.concatenate((lay.force[s], lay.torque[s])) for s in SIDES]
            + [lay.gyro, lay.accel, lay.joint_pos[order_q], lay.joint_vel[order_v]]
        ).astype(np.int64)
        jp = self._index[18:30]
        jv = self._index[30:42]
        contiguous = np.array_equal(jp, np.arange(jp[0], jp[0] + 12)) and np.array_equal(
            jv, np.arange(jv[0], jv[0] + 12)
        )
        self._jp = slice(int(jp[0]), int(jp[0]) + 12) if contiguous else jp
        self._jv = slice(int(jv[0]), int(jv[0]) + 12) if contiguous else jv
        pm, pd = self._pm, self._pd
        pin.centerOfMass(pm, pd, self._q0, self._v0)
        jl, jr = self._ankle_joint
        self._views = (
            pd.oMi[jl].rotation, pd.oMi[jl].translation,
            pd.oMi[jr].rotation, pd.oMi[jr].translation,
            pd.v[jl].linear, pd.v[jl].angular, pd.v[jr].linear, pd.v[jr].angular,
            pd.com[0], pd.vcom[0],
        )  # fmt: skip
        self._sync_kernel_state()
        # Compile (or load from the cache) now rather than at the first tick.
        y = np.zeros(lay.size)
        y[lay.quat[0]] = 1.0
        kernels.estimate(self._buffer.array, y, self._index, *self._views)
        self._sync_kernel_state()

    def _sync_kernel_state(self) -> None:
        """Copy the filter's state (attributes) into the kernel's record."""
        st = self._st
        st.quat[:] = self.quat
        st.bias[:] = self.bias
        st.vel[:] = self.vel
        st.anchor[...] = self.anchor
        st.anchor_rot[:] = self.anchor_rot
        st.anchor_pos[:] = self.anchor_pos
        st.floor_z[...] = self.floor_z
        st.contact[:] = self.contact
        st.count[:] = self._count

    # ------------------------------------------------------------------ interface
    def reset(self, data: mujoco.MjData) -> None:
        """Start at ``data``'s true pose, at rest, both feet in contact, anchored to the
        left sole (the pose a real robot's odometry starts from: where it was placed)."""
        q, _ = self._to_pin(data.qpos, data.qvel)
        self._q_reset = q.copy()
        self._last_q = None
        self.quat = np.array((q[6], q[3], q[4], q[5]))
        self.bias = np.zeros(3)
        self.vel = np.zeros(3)
        self.contact = [True, True]
        self._count = [0, 0]
        pin.framesForwardKinematics(self._pm, self._pd, q)
        sole = self._pd.oMf[self.robot.sole_frame_ids[SIDES[0]]]
        self.anchor = 0
        self.anchor_rot = level_rotation(sole.rotation)
        self.anchor_pos = np.array(sole.translation)
        self.floor_z = float(sole.translation[2])
        self._sync_kernel_state()

    def update(self, t: float, data: mujoco.MjData) -> StateEstimate:
        """The estimate at ``t`` from ``data.sensordata`` through the sensor model; the
        frame read stays in :attr:`reading` until the next update."""
        self.reading = self.sensors.sample(data.sensordata)
        est = self.update_from_sensors(t, self.reading)
        self._last_q = est.q
        return est

    def step(self, data: mujoco.MjData) -> np.ndarray:
        """:meth:`update` without the :class:`StateEstimate` (the loop's fast path, the
        compiled filter only): the kernel's output, a new array (:data:`OUT`'s slices)."""
        self.reading = self.sensors.sample(data.sensordata)
        out = self._filter(self.reading)
        self._last_q = out[OUT["q"]]
        return out

    def sole_pose(self, side: str) -> pin.SE3:
        """World pose of the ``side`` sole at the last estimate (its base and encoders)."""
        fid = self.robot.sole_frame_ids[side]
        q = self._last_q if self._last_q is not None else self._q_reset
        pin.framesForwardKinematics(self._pm, self._fk_data, q)
        return self._fk_data.oMf[fid].copy()

    # ------------------------------------------------------------------ the filter
    def _filter(self, y: np.ndarray) -> np.ndarray:
        """The compiled tick on the sensor frame ``y``: the leg kinematics of its encoders
        (Pinocchio, base at the origin), then the kernel; its output (a new array)."""
        q0, v0 = self._q0, self._v0
        q0[7:] = y[self._jp]
        v0[6:] = y[self._jv]
        pin.centerOfMass(self._pm, self._pd, q0, v0)
        kernels.estimate(self._buffer.array, y, self._index, *self._views)
        return self._out.copy()

    def update_from_sensors(self, t: float, y: np.ndarray) -> StateEstimate:
        """One tick on the sensor frame ``y`` (the sensor model's output)."""
        if not self.compiled:
            from biped_dcm.sensing.estimator_reference import reference_update

            return reference_update(self, t, y)
        o = self._filter(y)
        return StateEstimate(
            t,
            o[OUT["q"]],
            o[OUT["v"]],
            o[OUT["com"]],
            o[OUT["com_vel"]],
            o[OUT["dcm"]],
            (o[OUT["contact"].start] != 0.0, o[OUT["contact"].start + 1] != 0.0),
            o[OUT["foot_fz"]],
            o[OUT["cop"]],
            SIDES[int(self._st.anchor)],
        )
