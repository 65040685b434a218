"""Where the robot starts: the ``stand`` keyframe placed on the initial footprints.

Before t = 0 the backend places the robot with :func:`place_on_initial_feet`, then
shifts its weight (:class:`~biped_dcm.backends.mujoco_phase.WeightShift`, run by the
backend's own tick); neither is judged nor timed.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from biped_dcm.gait import GaitSchedule, other
from biped_dcm.robot.ik import IKTargets, WholeBodyIK
from biped_dcm.robot.model import RobotModel

__all__ = ["place_on_initial_feet"]


def place_on_initial_feet(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    gait: GaitSchedule,
    sole_site: dict[str, int],
    stance_width: float,
    ik: WholeBodyIK,
    robot: RobotModel,
    pelvis: int,
) -> None:
    """Set ``data`` to the ``stand`` keyframe at rest, moved so that its feet sit on the
    schedule's initial footprints, and re-posed by the IK if ``stance_width`` [m] is not
    the keyframe's (its soles are 0.3 m apart): both soles flat on their footprints at
    the keyframe's sole height (keeping its static penetration), the COM over their
    middle at the keyframe's height. ``mj_forward`` has been called on the result."""
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    feet = gait.initial_feet
    mid = 0.5 * (feet["left"] + feet["right"])
    data.qpos[0] += mid[0]
    data.qpos[1] += mid[1]
    mujoco.mj_forward(model, data)
    gap = data.site_xpos[sole_site["left"], :2] - data.site_xpos[sole_site["right"], :2]
    if abs(float(np.linalg.norm(gap)) - stance_width) <= 1e-6:
        return
    first = gait.steps[0].support
    z = float(data.site_xpos[sole_site[first], 2])
    targets = IKTargets(
        stance=first,
        stance_sole=pin.SE3(np.eye(3), np.array([*feet[first], z])),
        com=np.array([mid[0], mid[1], float(data.subtree_com[pelvis, 2])]),
        swing_sole=pin.SE3(np.eye(3), np.array([*feet[other(first)], z])),
    )
    res = ik.solve(targets, robot.qpos_mj_to_pin(data.qpos))
    data.qpos[:] = robot.q_pin_to_mj(res.q)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
