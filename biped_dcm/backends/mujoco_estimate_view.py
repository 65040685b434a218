"""The state estimate in the recording: what the controller believed against what was.

:class:`EstimateView` fills, every tick (between ``observe`` and ``advance``, so the
estimate and MuJoCo's state are of the same instant), scalar channels the recording's
"Estimate" and "Sensors" tabs plot (:func:`biped_dcm.recording.standard_blueprint`):

* ``plots/estimate/dcm_x``, ``dcm_y``, ``com_x``, ``com_y``: ``[true, estimated]`` [m];
* ``plots/estimate/error``: ``[|DCM error|, |COM error|]`` [m], the estimate minus
  MuJoCo's state (horizontal DCM, 3D COM);
* ``plots/estimate/tilt``: ``[true, estimated, error]`` [rad], the pelvis z axis against
  the vertical, and the angle between the estimated and the true one;
* ``plots/estimate/contact``: per foot ``[sensed, MuJoCo]``, 1 in contact (left at 0-1,
  right at 2-3; MuJoCo's at 0.9 of the height so that both lines show): the estimator's
  contact state against a sole carrying load in MuJoCo's contacts;
* ``plots/sensors/gyro`` [rad/s], ``accel`` [m/s^2] (pelvis frame), ``ankle_force`` [N],
  ``ankle_torque`` [N m] (left x y z, right x y z, ankle sensor frames), ``encoders``
  [rad]: the readings the estimator read (after the sensor model: noisy, biased,
  rounded, late). With the ground-truth estimator: MuJoCo's exact readings, and the
  estimate is the truth (zero error).

Per tick :meth:`EstimateView.store` copies what these need into one row of a table of
its own (one write: the estimate, MuJoCo's COM, its velocity and pelvis orientation, the
contact flags, the sensor frame); :meth:`EstimateView.derive` turns the rows stored since
into the channels and the estimate's error metrics (:class:`~biped_dcm.sensing.errors.
EstimateErrors`), vectorised, each time the recorder is about to send (a filler of the
recorder's) and when the run's metrics are asked for. Pure numpy on MuJoCo's
arrays (no rerun): the recorder's channels are numpy buffers.
"""

from __future__ import annotations

import numpy as np

from biped_dcm.robot.model import JOINT_NAMES, SIDES
from biped_dcm.sensing.errors import EstimateErrors
from biped_dcm.sensing.sensors import SensorLayout

#: Height of MuJoCo's contact line against the sensed one, and the right foot's offset.
TRUE_CONTACT_HEIGHT = 0.9
RIGHT_OFFSET = 2.0

#: The row :meth:`EstimateView.store` writes: name -> width.
ROW = {
    "true_com": 3,
    "true_vel": 3,
    "true_quat": 4,  # MuJoCo's (quaternion w x y z)
    "dcm": 2,
    "com": 3,
    "quat": 4,  # the estimate's (quaternion x y z w)
    "contact": 2,
    "true_fz": 2,  # sensed contact flags (NaN: MuJoCo's), true loads [N]
}


def _tilt_xyzw(quat: np.ndarray) -> np.ndarray:
    """Angle ``(k,)`` [rad] of the z axes of ``quat`` ``(k, 4)`` (x y z w) from vertical."""
    x, y = quat[:, 0], quat[:, 1]
    r22 = 1.0 - 2.0 * (x * x + y * y) / np.sum(quat * quat, axis=1)
    return np.arccos(np.clip(r22, -1.0, 1.0))


class EstimateView:
    """Channels of the estimate against the truth (see the module doc), and its errors.

    Args:
        recorder: the run's recorder (or :class:`~biped_dcm.recording.NullRecorder`).
        model: the scene being simulated.
        n_ticks: the run's ticks at most.
        omega: the LIP's natural frequency [1/s], for the true DCM.

    Attributes:
        errors: the estimate's errors so far (the rows derived).
    """

    def __init__(self, recorder, model, n_ticks: int, omega: float) -> None:
        self.omega = omega
        self.errors = EstimateErrors()
        self.layout = lay = SensorLayout(model)
        self.columns: dict[str, slice] = {}
        offset = 0
        for name, width in {**ROW, "reading": lay.size}.items():
            self.columns[name] = slice(offset, offset + width)
            offset += width
        self.rows = np.full((n_ticks, offset), np.nan)
        self.stored = 0  # rows written
        self.done = 0  # rows derived
        xy = ["true", "estimated"]
        ch = recorder.channel
        self.dcm_x = ch("plots/estimate/dcm_x", 2, names=xy)
        self.dcm_y = ch("plots/estimate/dcm_y", 2, names=xy)
        self.com_x = ch("plots/estimate/com_x", 2, names=xy)
        self.com_y = ch("plots/estimate/com_y", 2, names=xy)
        self.error = ch("plots/estimate/error", 2, names=["|DCM error|", "|COM error|"])
        self.tilt = ch("plots/estimate/tilt", 3, names=["true", "estimated", "error"])
        self.contact = ch(
            "plots/estimate/contact", 4,
            names=[f"{s} {w}" for s in SIDES for w in ("sensed", "MuJoCo")],
        )  # fmt: skip
        axes = [f"{s} {a}" for s in SIDES for a in "xyz"]
        self.gyro = ch("plots/sensors/gyro", 3, names=list("xyz"))
        self.accel = ch("plots/sensors/accel", 3, names=list("xyz"))
        self.force = ch("plots/sensors/ankle_force", 6, names=axes)
        self.torque = ch("plots/sensors/ankle_torque", 6, names=axes)
        self.encoders = ch("plots/sensors/encoders", 12, names=list(JOINT_NAMES))
        r = self.columns["reading"].start
        self._force_idx = r + np.concatenate([lay.force[s] for s in SIDES])
        self._torque_idx = r + np.concatenate([lay.torque[s] for s in SIDES])
        self._gyro_idx, self._accel_idx = r + lay.gyro, r + lay.accel
        self._encoder_idx = r + lay.joint_pos
        recorder.add_filler(self.derive)

    def store(self, tick: int, est, truth, true_quat, sensed_contact, reading, true_fz) -> None:
        """Row ``tick``: the estimate ``est`` (an
        :class:`~biped_dcm.backends.mujoco_estimate.Estimate`), the truth of the same
        instant (``truth``: a :class:`~biped_dcm.backends.base.Measurement` of MuJoCo's COM
        and its velocity; ``true_quat``: the pelvis quaternion, w x y z, normalised), the
        estimator's contact flags (``None``: MuJoCo's), the sensor frame it read, and the
        soles' true loads (2,) [N] of the last step (MuJoCo's contacts)."""
        contact = _NO_FLAGS if sensed_contact is None else sensed_contact
        np.concatenate(
            (truth.com, truth.com_vel, true_quat, est.dcm, est.com, est.q[3:7], contact,
             true_fz, reading),
            out=self.rows[tick],
        )  # fmt: skip
        self.stored = tick + 1

    def derive(self, upto: int | None = None) -> None:
        """Turn rows ``[done, upto)`` (default: all stored) into the channels and the
        error metrics."""
        lo, hi = self.done, self.stored if upto is None else min(upto, self.stored)
        if hi <= lo:
            return
        rows, c = self.rows[lo:hi], self.columns
        true_com, true_vel = rows[:, c["true_com"]], rows[:, c["true_vel"]]
        true_dcm = true_com[:, :2] + true_vel[:, :2] / self.omega
        dcm, com = rows[:, c["dcm"]], rows[:, c["com"]]
        quat, true_quat = rows[:, c["quat"]], rows[:, c["true_quat"]]
        e_dcm, e_com, e_tilt = self.errors.add(dcm, com, quat, true_dcm, true_com, true_quat)
        self.dcm_x[lo:hi, 0], self.dcm_x[lo:hi, 1] = true_dcm[:, 0], dcm[:, 0]
        self.dcm_y[lo:hi, 0], self.dcm_y[lo:hi, 1] = true_dcm[:, 1], dcm[:, 1]
        self.com_x[lo:hi, 0], self.com_x[lo:hi, 1] = true_com[:, 0], com[:, 0]
        self.com_y[lo:hi, 0], self.com_y[lo:hi, 1] = true_com[:, 1], com[:, 1]
        self.error[lo:hi, 0], self.error[lo:hi, 1] = e_dcm, e_com
        self.tilt[lo:hi, 0] = _tilt_xyzw(true_quat[:, [1, 2, 3, 0]])
        self.tilt[lo:hi, 1] = _tilt_xyzw(quat)
        self.tilt[lo:hi, 2] = e_tilt
        mj = (rows[:, c["true_fz"]] > 0.0).astype(float)
        sensed = rows[:, c["contact"]]
        sensed = np.where(np.isnan(sensed), mj, sensed)
        for k in range(2):
            self.contact[lo:hi, 2 * k] = RIGHT_OFFSET * k + sensed[:, k]
            self.contact[lo:hi, 2 * k + 1] = RIGHT_OFFSET * k + TRUE_CONTACT_HEIGHT * mj[:, k]
        self.gyro[lo:hi] = rows[:, self._gyro_idx]
        self.accel[lo:hi] = rows[:, self._accel_idx]
        self.force[lo:hi] = rows[:, self._force_idx]
        self.torque[lo:hi] = rows[:, self._torque_idx]
        self.encoders[lo:hi] = rows[:, self._encoder_idx]
        self.done = hi


_NO_FLAGS = (np.nan, np.nan)
