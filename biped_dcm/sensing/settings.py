"""The ``[sensing]`` table of a scenario: which estimator, and the sensor model's figures.

Parsed by :func:`parse_sensing` from the scenario reader (kept apart from
:mod:`biped_dcm.scenario` so that the table has one home). Every key is documented in
``scenarios/README.md``; the defaults and where each figure comes from are in
:class:`SensingSpec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from biped_dcm.errors import ScenarioError

ESTIMATORS = ("kinematic_inertial", "ground_truth")


@dataclass(frozen=True)
class SensingSpec:
    """What the robot's controller knows, and how well (``backend = "mujoco"``).

    Every noise figure is one standard deviation of white noise added to each sample
    (1 kHz); the effective figure is ``noise_scale`` times the one given here.

    Defaults, typical of a small electric humanoid of today:

    * ``gyro_noise`` 0.005 rad/s: a consumer MEMS gyroscope (the 6-axis IMU class found
      on small humanoids) has a rate-noise density of order 0.005-0.015 deg/s/sqrt(Hz);
      over the ~500 Hz bandwidth of a 1 kHz stream that is 0.1-0.3 deg/s, i.e.
      0.002-0.006 rad/s.
    * ``gyro_bias`` 0.002 rad/s: standard deviation of the constant offset left per axis
      after the start-up calibration at rest (zero-rate offsets of this class drift by
      some 0.1 deg/s with temperature and over a run).
    * ``accel_noise`` 0.03 m/s^2: accelerometers of the same class have a noise density
      of order 100-200 micro-g/sqrt(Hz), 0.02-0.04 m/s^2 over the same bandwidth.
    * ``orientation_noise`` 0.001 rad: the orientation an IMU's own fusion reports
      (``imu_quat``; read and noised, not used by the kinematic-inertial estimator).
    * ``encoder_resolution`` 3.835e-4 rad: a 14-bit absolute magnetic encoder on the
      joint output (2 pi / 16384), the usual sensor of small humanoid joints;
      readings are rounded to it.
    * ``encoder_noise`` 1e-4 rad: electrical noise of such an encoder before rounding
      (a few counts' jitter at most).
    * ``joint_velocity_noise`` 0.02 rad/s: the velocity a joint drive reports, a
      filtered difference of its motor-side encoder.
    * ``force_noise`` 0.5 N and ``torque_noise`` 0.02 N m: a compact 6-axis ankle
      force/torque sensor (full scale some 500 N / 20 N m, noise of order 0.1 % of
      full scale).
    * ``latency`` 0.002 s: a bus cycle from the drives and the IMU to the controller
      (EtherCAT-type buses at 1 kHz deliver the previous cycle's readings) plus the
      IMU's own filter delay; a whole number of ticks.

    Attributes:
        estimator: ``"kinematic_inertial"`` (the default: from the sensors) or
            ``"ground_truth"`` (MuJoCo's state, for comparison; the sensor figures are
            then unused).
        seed: seed of the sensor noise and bias draws.
        latency: age of every reading when the controller gets it [s].
        noise_scale: multiplies every noise, bias and resolution figure (0 = exact
            readings, still estimated).
    """

    estimator: str = "kinematic_inertial"
    seed: int = 0
    latency: float = 0.002
    noise_scale: float = 1.0
    gyro_noise: float = 0.005
    gyro_bias: float = 0.002
    accel_noise: float = 0.03
    orientation_noise: float = 0.001
    encoder_resolution: float = 2.0 * math.pi / 16384
    encoder_noise: float = 1e-4
    joint_velocity_noise: float = 0.02
    force_noise: float = 0.5
    torque_noise: float = 0.02

    def latency_ticks(self, dt: float) -> int:
        """The latency in whole ticks of ``dt`` [s]."""
        return int(round(self.latency / dt))

    def scaled(self, name: str) -> float:
        """A noise figure times ``noise_scale``."""
        return self.noise_scale * float(getattr(self, name))


#: Per-sensor figures of :class:`SensingSpec`: key -> (unit, meaning, largest value
#: accepted). The bounds are far beyond any sensor (and ``noise_scale`` multiplies them
#: by up to 100 more); they keep the readings finite.
SENSOR_FIGURES = {
    "gyro_noise": ("rad/s", "gyroscope white noise, per axis", 10.0),
    "gyro_bias": ("rad/s", "standard deviation of the gyroscope's constant bias, per axis", 10.0),
    "accel_noise": ("m/s^2", "accelerometer white noise, per axis", 100.0),
    "orientation_noise": ("rad", "IMU orientation (imu_quat) noise, per axis", 1.0),
    "encoder_resolution": ("rad", "joint encoder quantum (readings rounded to it)", 1.0),
    "encoder_noise": ("rad", "joint encoder white noise before rounding", 1.0),
    "joint_velocity_noise": ("rad/s", "joint velocity white noise", 100.0),
    "force_noise": ("N", "ankle force sensor white noise, per axis", 1000.0),
    "torque_noise": ("N m", "ankle torque sensor white noise, per axis", 100.0),
}


def parse_sensing(reader, backend: str, dt: float) -> SensingSpec:
    """The ``[sensing]`` table from a scenario's ``_Reader`` of it.

    Args:
        reader: the scenario reader of the table (``top.sub("sensing")``).
        backend: the scenario's backend (the table applies to ``"mujoco"`` only).
        dt: the tick [s] (the latency must be a whole number of ticks).

    Raises:
        ScenarioError: a wrong type or value, an unknown key, or the table on the
            ``lip`` backend; the message names the file, the key and the value.
    """
    d = SensingSpec()
    given = bool(reader.table)
    estimator = reader.string("estimator", d.estimator, ESTIMATORS)
    seed = reader.raw("seed", d.seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise reader.fail("seed", f"expected an integer in [0, 2^63), got {seed!r}")
    latency = reader.number("latency", d.latency, low=0.0, high=0.1)
    ticks = latency / dt
    if abs(ticks - round(ticks)) > 1e-6:
        raise reader.fail(
            "latency", f"must be a whole number of ticks of sim.dt = {dt:g} s, got {latency:g}"
        )
    noise_scale = reader.number("noise_scale", d.noise_scale, low=0.0, high=100.0)
    figures = {
        name: reader.number(name, getattr(d, name), low=0.0, high=high)
        for name, (_, _, high) in SENSOR_FIGURES.items()
    }
    reader.done()
    if backend != "mujoco" and given:
        raise ScenarioError(
            reader.path, "sensing", 'the [sensing] table only applies to backend = "mujoco"'
        )
    return SensingSpec(
        estimator=estimator, seed=seed, latency=latency, noise_scale=noise_scale, **figures
    )


def sensing_resolved(spec: SensingSpec, dt: float) -> dict:
    """The settings as the results JSON's ``sensing`` object (``latency_ticks`` added)."""
    out = {f.name: getattr(spec, f.name) for f in fields(spec)}
    out["latency_ticks"] = spec.latency_ticks(dt)
    return out
