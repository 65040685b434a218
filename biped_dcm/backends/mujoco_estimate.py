"""Sense and estimate: the first two steps of the robot's tick.

:class:`Sensors` holds what the robot's sensors gave after the last step: the soles'
loads (vertical force per foot and the CoP of the loaded soles, the ankle force/torque
sensors' job; the contact forces of a tick exist only after ``mj_step2``, so they are
read then, :meth:`Sensors.read_loads`).

An estimator turns them (and whatever else it is given) into an :class:`Estimate`: the
one state everything downstream of it uses (the ZMP controller, the support phase, the
targets, the IK, the joint level). Two implement it (``[sensing] estimator``):
:class:`SensedEstimator`, the default, from the robot's own sensors through the sensor
model (:mod:`biped_dcm.sensing`), and :class:`GroundTruthEstimator`, which reads the base,
joints and COM from MuJoCo's state, i.e. an estimator with perfect information.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
import pinocchio as pin

from biped_dcm.backends.base import Measurement
from biped_dcm.backends.mujoco_contacts import SoleContacts
from biped_dcm.robot.estimator_kernels import OUT
from biped_dcm.robot.model import RobotModel
from biped_dcm.sensing.state import GroundTruthEstimator as TrueState


class Sensors:
    """The robot's sensor readings between two ticks.

    Args:
        model: the scene.
        sole_geom: the sole geom id of each side.

    Attributes:
        contacts: the soles' loads of the last step (``foot_fz`` (2,) [N], ``cop`` (2,)
            [m], NaN when no sole carries load).
    """

    def __init__(self, model: mujoco.MjModel, sole_geom: dict[str, int]) -> None:
        self.contacts = SoleContacts(model, sole_geom)

    def read_loads(self, d: mujoco.MjData) -> None:
        """Read the soles' loads of the tick just stepped (after ``mj_step2``)."""
        self.contacts.read(d)


@dataclass
class Estimate(Measurement):
    """The estimated state at the start of a tick (the loop's :class:`Measurement` plus
    what the robot's own controllers need).

    Attributes:
        q: ``(19,)`` Pinocchio configuration (base pose, quaternion x y z w, joints).
        v: ``(18,)`` Pinocchio velocity (base twist in the pelvis frame, joints).
        foot_fz: ``(2,)`` vertical load of each sole [N] (:data:`SIDES` order).

    ``q`` and ``v`` are the estimator's buffers: valid until its next :meth:`update`.
    """

    q: np.ndarray
    v: np.ndarray
    foot_fz: np.ndarray


class Estimator(Protocol):
    """Turns the sensor readings into the state the controllers use.

    Attributes (for the recording, valid until the next :meth:`update`):
        reading: the sensor frame (``sensordata`` layout) the last update read.
        contact: the feet in contact as the estimator senses them (:data:`SIDES`
            order), or ``None`` when it takes MuJoCo's contacts.
    """

    reading: np.ndarray
    contact: tuple[bool, bool] | None

    def update(self, t: float, sensors: Sensors) -> Estimate:
        """The state at time ``t`` [s] (positions after ``mj_step1``)."""

    def sole_pose(self, side: str) -> pin.SE3:
        """The current world pose of a sole (read when it lands)."""


class GroundTruthEstimator:
    """MuJoCo's own state as the estimate: base, joints, whole-body COM and its velocity
    (:class:`biped_dcm.sensing.state.GroundTruthEstimator`, the one ground truth the
    offline comparisons use too, behind the tick's interface), with the soles' loads the
    contact forces gave.

    Args:
        model, data: the scene being simulated.
        robot: the Pinocchio model (its configuration order).
        omega: the LIP's natural frequency [1/s], for the DCM.
        sole_site: the sole-centre site id of each side.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        robot: RobotModel,
        omega: float,
        sole_site: dict[str, int],
    ) -> None:
        self.data = data
        self.sole_site = sole_site
        self.truth = TrueState(robot, model, omega)
        self.contact = None

    @property
    def reading(self) -> np.ndarray:
        """MuJoCo's exact sensor readings."""
        return self.data.sensordata

    def update(self, t: float, sensors: Sensors) -> Estimate:
        loads = sensors.contacts
        self.truth.set_contact_forces(loads.foot_fz, loads.cop)
        e = self.truth.update(t, self.data)
        return Estimate(t, e.com, e.com_vel, e.dcm, e.cop, e.q, e.v, e.foot_fz)

    def sole_pose(self, side: str) -> pin.SE3:
        sid, d = self.sole_site[side], self.data
        return pin.SE3(d.site_xmat[sid].reshape(3, 3).copy(), d.site_xpos[sid].copy())


class SensedEstimator:
    """The kinematic-inertial estimator (:mod:`biped_dcm.sensing.estimator`) behind the
    tick's :class:`Estimator` interface: it reads only the robot's sensors (``sensordata``,
    through the seeded sensor model), never MuJoCo's state.

    Args:
        model, data: the scene being simulated (``data.sensordata`` is what it reads).
        robot: the Pinocchio model.
        omega: the LIP's natural frequency [1/s], for the DCM.
        spec: the ``[sensing]`` settings.
        dt: the tick [s].
    """

    def __init__(self, model, data, robot: RobotModel, omega: float, spec, dt: float) -> None:
        from biped_dcm.sensing.estimator import KinematicInertialEstimator

        self.data = data
        self.filter = KinematicInertialEstimator(robot, model, spec, dt, omega)
        self.contact: tuple[bool, bool] | None = (True, True)

    def reset(self, data: mujoco.MjData) -> None:
        """Start from the robot's true pose where it was placed, at rest."""
        self.filter.reset(data)

    @property
    def reading(self) -> np.ndarray:
        """The sensor frame the last update read (noisy, biased, rounded, late)."""
        return self.filter.reading

    def update(self, t: float, sensors: Sensors) -> Estimate:
        if not self.filter.compiled:
            e = self.filter.update(t, self.data)
            self.contact = e.contact
            return Estimate(t, e.com, e.com_vel, e.dcm, e.cop, e.q, e.v, e.foot_fz)
        o = self.filter.step(self.data)
        flags = o[OUT["contact"]].tolist()
        self.contact = (flags[0] != 0.0, flags[1] != 0.0)
        return Estimate(t, o[OUT["com"]], o[OUT["com_vel"]], o[OUT["dcm"]], o[OUT["cop"]],
                        o[OUT["q"]], o[OUT["v"]], o[OUT["foot_fz"]])  # fmt: skip

    def sole_pose(self, side: str) -> pin.SE3:
        return self.filter.sole_pose(side)


def make_estimator(spec, model, data, robot: RobotModel, omega, sole_site, dt) -> Estimator:
    """The estimator ``[sensing] estimator`` names."""
    if spec.estimator == "ground_truth":
        return GroundTruthEstimator(model, data, robot, omega, sole_site)
    return SensedEstimator(model, data, robot, omega, spec, dt)
