"""Run an estimator offline on a :class:`~biped_dcm.sensing.replay.Recording` and compare it
with the true state, tick by tick."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from biped_dcm.robot.model import load_mujoco, robot_model
from biped_dcm.sensing.estimator import KinematicInertialEstimator, tilt_between
from biped_dcm.sensing.replay import Recording
from biped_dcm.sensing.settings import SensingSpec


@dataclass
class Replay:
    """Estimated and true series of a replayed recording (rows = the recording's ticks)."""

    t: np.ndarray
    dcm: np.ndarray
    dcm_true: np.ndarray
    com: np.ndarray
    com_true: np.ndarray
    com_vel: np.ndarray
    tilt_error: np.ndarray
    base_error: np.ndarray
    contact: np.ndarray
    cop: np.ndarray
    foot_fz: np.ndarray
    anchor: list
    sensors: np.ndarray
    estimator: KinematicInertialEstimator

    def figures(self, t_from: float = 0.0) -> dict[str, float]:
        """RMS / max errors over ``t >= t_from``."""
        rows = self.t >= t_from
        e_dcm = np.linalg.norm(self.dcm[rows] - self.dcm_true[rows], axis=1)
        e_com = np.linalg.norm(self.com[rows] - self.com_true[rows], axis=1)
        return {
            "estimate_dcm_error_rms": float(np.sqrt(np.mean(e_dcm**2))),
            "estimate_dcm_error_max": float(e_dcm.max()),
            "estimate_com_error_rms": float(np.sqrt(np.mean(e_com**2))),
            "estimate_tilt_error_max": float(self.tilt_error[rows].max()),
            "base_position_error_max": float(self.base_error[rows].max()),
        }


def replay(rec: Recording, spec: SensingSpec, predict: bool = True) -> Replay:
    """Feed ``rec``'s exact sensor readings through the sensor model and the
    kinematic-inertial estimator; compare with ``rec``'s true state."""
    robot = robot_model()
    model, data = load_mujoco(scene=True)
    est = KinematicInertialEstimator(robot, model, spec, rec.dt, rec.omega, predict=predict)
    data.qpos[:] = rec.qpos[0]
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    est.reset(data)
    n = len(rec.t)
    out = {k: np.zeros((n, 2)) for k in ("dcm", "cop", "foot_fz")}
    out["com"] = np.zeros((n, 3))
    out["com_vel"] = np.zeros((n, 3))
    contact = np.zeros((n, 2), dtype=bool)
    tilt = np.zeros(n)
    base = np.zeros(n)
    sensors = np.zeros_like(rec.sensordata)
    anchor = []
    for i in range(n):
        y = est.sensors.sample(rec.sensordata[i])
        sensors[i] = y
        e = est.update_from_sensors(float(rec.t[i]), y)
        out["dcm"][i], out["com"][i], out["com_vel"][i] = e.dcm, e.com, e.com_vel
        out["cop"][i], out["foot_fz"][i] = e.cop, e.foot_fz
        contact[i] = e.contact
        anchor.append(e.anchor)
        qt = rec.qpos[i]
        tilt[i] = tilt_between(e.q[3:7], np.array((qt[4], qt[5], qt[6], qt[3])))
        base[i] = np.linalg.norm(e.q[0:3] - qt[0:3])
    dcm_true = rec.com[:, :2] + rec.com_vel[:, :2] / rec.omega
    return Replay(
        t=rec.t, dcm_true=dcm_true, com_true=rec.com, tilt_error=tilt, base_error=base,
        contact=contact, anchor=anchor, sensors=sensors, estimator=est, **out,
    )  # fmt: skip
