"""A robot run recorded tick by tick for offline estimation (:class:`Recording`): the
exact sensor readings and MuJoCo's true state at every control tick, from the first tick
of the weight shift on. The robot backend makes one
(:func:`biped_dcm.backends.mujoco_replay.record_run`); :mod:`biped_dcm.sensing.offline`
runs an estimator on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Recording:
    """Per control tick (rows), before the tick's control:

    Attributes:
        t: time [s] (negative during the weight shift).
        sensordata: MuJoCo's exact sensor readings (n, nsensordata).
        qpos, qvel: MuJoCo's state (n, 19), (n, 18).
        com, com_vel: true whole-body COM and its velocity (n, 3).
        sole_contact: (n, 2) bool, a sole geom touches the floor (SIDES order).
        foot_fz: (n, 2) vertical contact force per sole [N], of the previous step.
        cop: (n, 2) CoP of the contacts of the previous step [m] (NaN unloaded).
        dt: the tick [s]; omega: the plan's [1/s]; fell: the run ended in a fall.
    """

    t: np.ndarray
    sensordata: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    sole_contact: np.ndarray
    foot_fz: np.ndarray
    cop: np.ndarray
    dt: float
    omega: float
    fell: bool
