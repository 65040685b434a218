"""The robot under step adjustment (docs/stepping.md): following a re-made plan, and
the soles' clearance judged from MuJoCo's true state.

- :func:`follow_plan`: the gait schedule of the new plan for the support phase and the
  targets, and the running swing re-aimed smoothly at the adapted footprint and
  touch-down time (:meth:`Targets.retarget`);
- :class:`SoleClearance`: the smallest distance between the two sole boxes over the run
  (``metrics.sole_clearance_min`` [m]; the soles do not collide in the model, so this is
  what tells a swing sole passing through the stance sole), and per tick how deep they
  overlap (the ``sole_overlap`` series a recovery is judged on, ``[recovery]
  sole_overlap``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.gait import gait_schedule
from biped_dcm.robot.truth_kernels import box_gap_bound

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

    Attributes:
        minimum: the smallest distance so far [m] (negative: the boxes overlapped).
        overlap: per tick counted, how deep the boxes overlap [m] (0 when apart).
    """

    def __init__(self, model, geoms: tuple[int, int]) -> None:
        self.model = model
        self.geoms = geoms
        self.minimum = np.inf
        self.overlap: list[float] = []
        self._fromto = np.zeros(6)
        self._size = model.geom_size  # the soles are boxes (robot_model checks the MJCF)
        box_gap_bound(np.zeros((2, 3)), np.zeros((2, 9)), np.ones((2, 3)), 0, 1)  # load

    def update(self, data) -> None:
        """Count this tick's distance (negative if the boxes overlap) and overlap; the
        distance is computed only when a lower bound on it
        (:func:`~biped_dcm.robot.truth_kernels.box_gap_bound`) is below the minimum so
        far or below zero (the boxes may overlap)."""
        a, b = self.geoms
        bound = box_gap_bound(data.geom_xpos, data.geom_xmat, self._size, a, b)
        if bound >= self.minimum and bound >= 0.0:
            self.overlap.append(0.0)
            return
        dist = float(mujoco.mj_geomDistance(self.model, data, a, b, CLEARANCE_RANGE, self._fromto))
        self.minimum = min(self.minimum, dist)
        self.overlap.append(max(-dist, 0.0))

    def series(self) -> dict[str, np.ndarray]:
        """``sole_overlap`` ``(ticks,)`` [m]: how deep the soles overlapped, per tick."""
        return {"sole_overlap": np.array(self.overlap)}

    def metrics(self) -> dict:
        """``sole_clearance_min`` [m] (None before any tick)."""
        return {"sole_clearance_min": float(self.minimum) if np.isfinite(self.minimum) else None}
