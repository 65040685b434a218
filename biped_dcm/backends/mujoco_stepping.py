"""The robot under step adjustment (docs/stepping.md): following a re-made plan, and
the soles' clearance judged from MuJoCo's true state.

- :func:`follow_plan`: the gait schedule of the new plan for the support phase and the
  targets, and the running swing re-aimed smoothly at the adapted footprint and
  touch-down time (:meth:`Targets.retarget`);
- :class:`SoleClearance`: the smallest distance between the two sole boxes over the run
  (``metrics.sole_clearance_min`` [m]; the soles do not collide in the model, so this is
  what tells a swing sole passing through the stance sole).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from biped_dcm.gait import gait_schedule

#: Distances beyond this are not computed exactly (the soles are far apart) [m].
CLEARANCE_RANGE = 1.0


def follow_plan(backend, plan) -> None:
    """Make ``backend`` (a :class:`~biped_dcm.backends.mujoco.MujocoBackend`) follow
    ``plan`` from its current time on."""
    gait = gait_schedule(plan, backend.scenario.robot.stance_width)
    backend.plan = plan
    backend.gait = backend.phase.gait = gait
    backend.targets.retarget(backend.t, gait)


class SoleClearance:
    """The smallest distance between the two sole geoms, tick by tick (true state).

    Args:
        model: the MuJoCo model.
        geoms: the two sole geom ids.
    """

    def __init__(self, model, geoms: tuple[int, int]) -> None:
        self.model = model
        self.geoms = geoms
        self.minimum = np.inf
        self._fromto = np.zeros(6)
        # The two boxes' circumscribed radii summed [m]: they are at least their centres'
        # distance minus this apart.
        self._reach = sum(float(np.linalg.norm(model.geom_size[g])) for g in geoms)

    def update(self, data) -> None:
        """Count this tick's distance (negative if the boxes overlap); skipped when the
        boxes' centres are too far apart for it to be below the minimum so far."""
        xpos = data.geom_xpos
        (ax, ay, az), (bx, by, bz) = xpos[self.geoms[0]].tolist(), xpos[self.geoms[1]].tolist()
        if (
            math.sqrt((ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2) - self._reach
            >= self.minimum
        ):
            return
        dist = mujoco.mj_geomDistance(
            self.model, data, self.geoms[0], self.geoms[1], CLEARANCE_RANGE, self._fromto
        )
        self.minimum = min(self.minimum, float(dist))

    def metrics(self) -> dict:
        """``sole_clearance_min`` [m] (None before any tick)."""
        return {"sole_clearance_min": float(self.minimum) if np.isfinite(self.minimum) else None}
