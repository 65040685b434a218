"""The robot's sensors: where their readings sit in MuJoCo's ``sensordata``, and the sensor
model that turns MuJoCo's exact readings into what the controller gets.

:class:`SensorLayout` finds every sensor of ``mjcf/biped.xml`` by name (no hard-coded
index). :class:`SensorModel` adds, per tick and in this order: a constant gyroscope bias,
white noise on every channel, rounding of the joint encoders to their resolution, and a
latency of whole ticks (a ring buffer). All draws come from one seeded generator, in a
fixed order, so a run is reproducible bit for bit. MuJoCo's own ``noise`` attribute is
not applied by MuJoCo, which is why this module exists.

Timing: position- and velocity-stage sensors (encoders, gyroscope, orientation) describe
the state after ``mj_step1``; acceleration-stage ones (accelerometer, ankle force/torque)
hold the last ``mj_step2``, i.e. the tick before, as MuJoCo computes them.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.errors import ModelFileError
from biped_dcm.robot import estimator_kernels as kernels
from biped_dcm.robot.model import JOINT_NAMES, SIDES
from biped_dcm.sensing.settings import SensingSpec


class SensorLayout:
    """Addresses of the robot's sensors in ``sensordata``.

    Attributes:
        size: length of ``sensordata``.
        force, torque: per side, the (3,) index arrays of the ankle force / torque sensor
            (force and torque on the foot from the leg, ankle F/T site frame).
        gyro, accel: (3,) index arrays of the IMU's angular velocity and specific force
            (pelvis frame).
        quat: (4,) index array of the IMU orientation (w x y z).
        joint_pos, joint_vel: (12,) index arrays, in :data:`JOINT_NAMES` order.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.size = int(model.nsensordata)

        def block(name: str, dim: int) -> np.ndarray:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
            if sid < 0:
                raise ModelFileError("biped.xml", f"sensor {name!r} missing")
            if int(model.sensor_dim[sid]) != dim:
                raise ModelFileError("biped.xml", f"sensor {name!r} has dimension "
                                     f"{int(model.sensor_dim[sid])}, expected {dim}")  # fmt: skip
            adr = int(model.sensor_adr[sid])
            return np.arange(adr, adr + dim)

        self.force = {s: block(f"{s}_ankle_force", 3) for s in SIDES}
        self.torque = {s: block(f"{s}_ankle_torque", 3) for s in SIDES}
        self.gyro = block("imu_gyro", 3)
        self.accel = block("imu_accel", 3)
        self.quat = block("imu_quat", 4)
        self.joint_pos = np.concatenate([block(f"{j}_pos", 1) for j in JOINT_NAMES])
        self.joint_vel = np.concatenate([block(f"{j}_vel", 1) for j in JOINT_NAMES])


class SensorModel:
    """Noise, bias, quantisation and latency of the robot's sensors (see the module doc).

    Args:
        layout: the sensors' addresses.
        spec: the figures (``noise_scale`` applied here) and the seed.
        dt: the tick [s].
        compiled: one compiled kernel per tick
            (:func:`biped_dcm.robot.estimator_kernels.sense`); ``False``: numpy.

    Attributes:
        sigma: (size,) white-noise standard deviation of each channel.
        bias: (size,) constant offset of each channel (the gyroscope's, drawn once).
        quantum: encoder resolution [rad] (0: no rounding).
        delay: latency in ticks.
    """

    def __init__(
        self, layout: SensorLayout, spec: SensingSpec, dt: float, compiled: bool = True
    ) -> None:
        self.layout = layout
        self.compiled = compiled
        self.spec = spec
        n = layout.size
        self._rng = np.random.Generator(np.random.PCG64(spec.seed))
        sigma = np.zeros(n)
        for s in SIDES:
            sigma[layout.force[s]] = spec.scaled("force_noise")
            sigma[layout.torque[s]] = spec.scaled("torque_noise")
        sigma[layout.gyro] = spec.scaled("gyro_noise")
        sigma[layout.accel] = spec.scaled("accel_noise")
        # A small rotation of angle a changes the quaternion's vector part by a / 2.
        sigma[layout.quat] = 0.5 * spec.scaled("orientation_noise")
        sigma[layout.joint_pos] = spec.scaled("encoder_noise")
        sigma[layout.joint_vel] = spec.scaled("joint_velocity_noise")
        self.sigma = sigma
        self.bias = np.zeros(n)
        self.bias[layout.gyro] = self._rng.standard_normal(3) * spec.scaled("gyro_bias")
        self.quantum = spec.scaled("encoder_resolution")
        self.delay = spec.latency_ticks(dt)
        self._ring = np.zeros((self.delay + 1, n))
        self._rows = list(self._ring)  # its rows, as views
        self._count = 0
        self._noise = np.empty(n)
        self._jp = layout.joint_pos.astype(np.int64)
        self._quat = layout.quat.astype(np.int64)

    def sample(self, sensordata: np.ndarray) -> np.ndarray:
        """Take this tick's exact ``sensordata`` and return what the controller reads now:
        the noisy reading of ``delay`` ticks ago (the first reading until there is one that
        old). The array returned is the model's buffer: read it before the next call."""
        self._rng.standard_normal(out=self._noise)
        if self.compiled:
            row = kernels.sense_into_ring(sensordata, self._noise, self.sigma, self.bias,
                                          self.quantum, self._jp, self._quat, self._ring,
                                          self._count)  # fmt: skip
            self._count += 1
            return self._rows[row]
        ring = self._ring
        slot = self._count % ring.shape[0]
        y = ring[slot]
        np.multiply(self._noise, self.sigma, out=y)
        y += sensordata
        y += self.bias
        if self.quantum > 0.0:
            jp = self._jp
            y[jp] = np.round(y[jp] / self.quantum) * self.quantum
        quat = y[self._quat]
        y[self._quat] = quat / np.sqrt(quat @ quat)
        self._count += 1
        if self._count <= self.delay:
            return ring[0]
        return ring[(slot + 1) % ring.shape[0]]
