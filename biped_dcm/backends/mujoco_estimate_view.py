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

Pure numpy on MuJoCo's arrays (no rerun): the recorder's channels are numpy buffers.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.robot.model import JOINT_NAMES, SIDES
from biped_dcm.sensing.estimator import tilt_of_quat_xyzw
from biped_dcm.sensing.sensors import SensorLayout

#: Height of MuJoCo's contact line against the sensed one, and the right foot's offset.
TRUE_CONTACT_HEIGHT = 0.9
RIGHT_OFFSET = 2.0


class EstimateView:
    """Channels of the estimate against the truth (see the module doc).

    Args:
        recorder: the run's recorder (or :class:`~biped_dcm.recording.NullRecorder`).
        model, data: the scene being simulated.
        pelvis: the pelvis body id (its subtree COM is the whole body's).
        omega: the LIP's natural frequency [1/s], for the true DCM.
    """

    def __init__(self, recorder, model: mujoco.MjModel, data: mujoco.MjData, pelvis: int,
                 omega: float) -> None:  # fmt: skip
        self.data, self.pelvis, self.omega = data, pelvis, omega
        self.layout = lay = SensorLayout(model)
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
        self._force_idx = np.concatenate([lay.force[s] for s in SIDES])
        self._torque_idx = np.concatenate([lay.torque[s] for s in SIDES])

    def record(self, tick: int, est, errors: tuple[float, float, float], sensed_contact,
               reading: np.ndarray, true_loads: np.ndarray) -> None:  # fmt: skip
        """Row ``tick``: the estimate ``est`` (an
        :class:`~biped_dcm.backends.mujoco_estimate.Estimate`), its errors against the
        truth (DCM [m], COM [m], tilt [rad]: :meth:`EstimateErrors.update`'s), the
        estimator's contact flags (``None``: MuJoCo's), the sensor frame it read, and the
        soles' true loads (2,) [N] of the last step (MuJoCo's contacts). MuJoCo's COM and
        its velocity must be current (``observe`` computed them)."""
        d = self.data
        com = d.subtree_com[self.pelvis]
        vel = d.subtree_linvel[self.pelvis]
        dx = float(com[0] + vel[0] / self.omega)
        dy = float(com[1] + vel[1] / self.omega)
        self.dcm_x[tick] = (dx, est.dcm[0])
        self.dcm_y[tick] = (dy, est.dcm[1])
        self.com_x[tick] = (com[0], est.com[0])
        self.com_y[tick] = (com[1], est.com[1])
        e_dcm, e_com, e_tilt = errors
        self.error[tick] = (e_dcm, e_com)
        w, x, y, z = d.qpos[3:7]
        t_true = tilt_of_quat_xyzw(np.array((x, y, z, w)))
        self.tilt[tick] = (t_true, tilt_of_quat_xyzw(est.q[3:7]), e_tilt)
        row = self.contact[tick]
        for k in range(2):
            mj = float(true_loads[k] > 0.0)
            sensed = mj if sensed_contact is None else float(sensed_contact[k])
            row[2 * k] = RIGHT_OFFSET * k + sensed
            row[2 * k + 1] = RIGHT_OFFSET * k + TRUE_CONTACT_HEIGHT * mj
        lay = self.layout
        self.gyro[tick] = reading[lay.gyro]
        self.accel[tick] = reading[lay.accel]
        self.force[tick] = reading[self._force_idx]
        self.torque[tick] = reading[self._torque_idx]
        self.encoders[tick] = reading[lay.joint_pos]
