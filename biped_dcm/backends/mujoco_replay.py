"""Record a robot run for offline estimation (a :class:`~biped_dcm.sensing.replay.Recording`):
:func:`record_run` runs a scenario through the closed loop (as the command line does)
with a :class:`RecordingBackend`, which only reads the simulation.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_dcm.backends.mujoco import MujocoBackend
from biped_dcm.robot.model import SIDES
from biped_dcm.sensing.replay import Recording

__all__ = ["RecordingBackend", "record_run"]


class RecordingBackend(MujocoBackend):
    """A :class:`MujocoBackend` that copies the state before each tick's control."""

    def __init__(self, scenario, plan) -> None:
        self._rows: list[tuple] = []
        self._sole_geoms: list[int] = []
        super().__init__(scenario, plan)

    def _tick(self, zmp, push, est, support, judged) -> None:
        m, d = self.model, self.data
        t = self.t if judged else -1.0
        loads = self.sensors.contacts
        mujoco.mj_subtreeVel(m, d)
        if not self._sole_geoms:
            self._sole_geoms = [m.geom(f"{side}_sole_box").id for side in SIDES]
        touching = [False, False]
        for i in range(d.ncon):
            c = d.contact[i]
            for k, g in enumerate(self._sole_geoms):
                if g in (c.geom1, c.geom2):
                    touching[k] = True
        self._rows.append((
            t, d.sensordata.copy(), d.qpos.copy(), d.qvel.copy(),
            d.subtree_com[self.pelvis].copy(), d.subtree_linvel[self.pelvis].copy(),
            np.array(touching), loads.foot_fz.copy(), loads.cop.copy(),
        ))  # fmt: skip
        super()._tick(zmp, push, est, support, judged)

    def recording(self, fell: bool) -> Recording:
        cols = list(zip(*self._rows, strict=True))
        t = np.array(cols[0], dtype=float)
        # The weight shift passes t = -1 for every tick: number them back from 0.
        setup = np.flatnonzero(t < 0)
        t[setup] = (np.arange(len(setup)) - len(setup)) * self.dt
        return Recording(
            t, *(np.array(c) for c in cols[1:]), dt=self.dt, omega=self.omega, fell=fell
        )


def record_run(scenario) -> Recording:
    """Run ``scenario`` (robot backend) closed loop and return its :class:`Recording`."""
    from biped_dcm.loop import build_plan, n_ticks_for, run_scenario
    from biped_dcm.recording import NullRecorder

    backend = RecordingBackend(scenario, build_plan(scenario))
    log = run_scenario(
        scenario, NullRecorder(n_ticks_for(scenario), scenario.sim.dt), backend=backend
    )
    return backend.recording(bool(log.fell))
