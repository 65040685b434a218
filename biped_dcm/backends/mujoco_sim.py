"""MuJoCo's side of the robot's tick: the scene with torque motors, the push, the step.

The step is split as MuJoCo splits it: :meth:`MujocoSim.finish_step` (``mj_step2``)
integrates the tick with the controls and pushes applied; afterwards positions and
contacts still describe the tick's start and the contact forces of the tick exist (the
soles' loads are read then); :meth:`MujocoSim.start_step` (``mj_step1``) computes the
positions, COM and contacts of the next tick, which its estimate reads.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.errors import ScenarioError
from biped_dcm.pushes import TickPush
from biped_dcm.robot.model import load_mujoco
from biped_dcm.scenario import Scenario


def push_bodies(scenario: Scenario, model: mujoco.MjModel | None = None) -> dict[str, int]:
    """MuJoCo body id of every body a ``[[push]]`` names (the robot's own MJCF if no
    ``model`` is given).

    Raises:
        ScenarioError: a push names a body the robot does not have (file, key, the
            bodies there are).
    """
    if model is None:
        model = load_mujoco(scene=True)[0]
    ids = {}
    for i, p in enumerate(scenario.pushes):
        if p.body is None:
            continue
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, p.body)
        if bid < 0:
            raise ScenarioError(
                scenario.path,
                f"push[{i}].body",
                f"no body {p.body!r} in the robot; "
                "bodies: " + ", ".join(model.body(j).name for j in range(1, model.nbody)),
            )
        ids[p.body] = bid
    return ids


class MujocoSim:
    """The scene at tick ``dt``. With ``[robot] joint_level = "torque"`` its position
    servos are turned into torque motors (ctrl = torque [N m]); with ``"position"`` the
    MJCF's servos stay as they are (ctrl = joint angle [rad], inside the joint range;
    force = kp (ctrl - q) - kv q', inside the forcerange [N m]).

    Args:
        scenario: the scenario (its tick, joint level and the bodies its pushes name).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.model, self.data = load_mujoco(scene=True)
        m = self.model
        m.opt.timestep = scenario.sim.dt
        if scenario.robot.joint_level == "torque":
            m.actuator_gainprm[:] = 0.0
            m.actuator_gainprm[:, 0] = 1.0
            m.actuator_biasprm[:] = 0.0
            m.actuator_ctrllimited[:] = 1
            m.actuator_ctrlrange[:] = m.actuator_forcerange
        self.pelvis = m.body("pelvis").id
        self._push_bodies = push_bodies(scenario, m)
        self._pushed = False

    def apply(self, ctrl: np.ndarray, push: TickPush | None) -> None:
        """Set the actuators' controls and the tick's pushes (the schedule's, each at the
        whole-body COM, eq. 16's point-mass equivalent, or at its named body); the last
        tick's pushes are removed."""
        d = self.data
        d.ctrl[:] = ctrl
        if self._pushed:
            d.xfrc_applied[:] = 0.0
            self._pushed = False
        if push is not None and push.active:
            for p in push.active:
                f = np.array([p.force[0], p.force[1], 0.0])
                if p.body is None:
                    body, point = self.pelvis, d.subtree_com[self.pelvis]
                else:
                    body = self._push_bodies[p.body]
                    point = d.xpos[body] + d.xmat[body].reshape(3, 3) @ np.asarray(p.point)
                d.xfrc_applied[body, :3] += f
                d.xfrc_applied[body, 3:] += np.cross(point - d.xipos[body], f)
            self._pushed = True

    def finish_step(self) -> None:
        """``mj_step2``: integrate the tick (its contact forces exist afterwards)."""
        mujoco.mj_step2(self.model, self.data)

    def start_step(self) -> None:
        """``mj_step1``: positions, COM and contacts of the next tick."""
        mujoco.mj_step1(self.model, self.data)
