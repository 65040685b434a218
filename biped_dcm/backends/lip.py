"""Point-mass (LIP) backend: the paper's own simulation, closed loop at 1 kHz.

Each tick holds the commanded ZMP and propagates the LIP with the exact closed
form (eq. 5); a push ``f`` enters as eq. (16), i.e. as a support-point shift of
``-z f / (m g) = -f / (m omega^2)``.
"""

from __future__ import annotations

import numpy as np

from biped_dcm.backends.base import Measurement
from biped_dcm.lip import dcm_from_com, lip_propagate
from biped_dcm.planner import DcmPlan
from biped_dcm.pushes import TickPush
from biped_dcm.scenario import Scenario
from biped_dcm.support import SupportPolygon, convex_polygon, sole_corners


class LipBackend:
    """A point mass at constant height over a ZMP it realises exactly."""

    name = "lip"

    def __init__(self, scenario: Scenario, plan: DcmPlan) -> None:
        self.plan = plan
        self.dt = scenario.sim.dt
        self.omega = plan.omega
        self.mass = scenario.model.mass
        self.com_height = scenario.model.com_height
        self.fall_dcm_error = scenario.sim.fall_dcm_error
        self.t = 0.0
        self.tick = 0
        start = plan.sample(0.0)
        self.com = start.com.copy()
        self.com_vel = start.com_vel.copy()
        self.last_zmp = start.zmp.copy()
        self._sole_size = (scenario.model.sole_length, scenario.model.sole_width)
        self.replan(plan)

    def replan(self, plan: DcmPlan) -> None:
        """Follow a re-made plan (step adjustment): its footprints and step times."""
        self.plan = plan
        length, width = self._sole_size
        self._soles = [
            SupportPolygon(sole_corners(np.asarray(f), 0.0, length, width)) for f in plan.footsteps
        ]
        self._double = {}
        for k in range(1, plan.n_steps):
            corners = np.vstack([self._soles[k - 1].vertices, self._soles[k].vertices])
            self._double[k] = SupportPolygon(convex_polygon(corners))

    def observe(self) -> Measurement:
        """The point mass's state (exact: it is the simulation's)."""
        return self.measure()

    def truth(self) -> Measurement:
        """The point mass measures itself exactly: :meth:`measure`."""
        return self.measure()

    def measure(self) -> Measurement:
        com = np.array([self.com[0], self.com[1], self.com_height])
        vel = np.array([self.com_vel[0], self.com_vel[1], 0.0])
        return Measurement(
            t=self.t,
            com=com,
            com_vel=vel,
            dcm=dcm_from_com(self.com, self.com_vel, self.omega),
            cop=self.last_zmp.copy(),
        )

    def support_polygon(self) -> SupportPolygon:
        plan = self.plan
        if self.t >= plan.t_end:
            return self._double.get(plan.n_steps - 1, self._soles[-1])
        k = plan.step_index(self.t)
        if k >= 1 and self.t - plan.step_start(k) < plan.double_supports[k]:
            return self._double[k]
        return self._soles[k]

    def advance(self, zmp: np.ndarray, push: TickPush) -> None:
        self.last_zmp = np.asarray(zmp, dtype=float).copy()
        effective = self.last_zmp - push.force / (self.mass * self.omega**2)
        state = lip_propagate(self.com, self.com_vel, effective, self.omega, self.dt)
        self.com, self.com_vel = state.com, state.com_vel
        self.tick += 1
        self.t = self.tick * self.dt

    def fall_reason(self) -> str | None:
        error = np.linalg.norm(
            dcm_from_com(self.com, self.com_vel, self.omega) - self.plan.dcm(self.t)
        )
        if error > self.fall_dcm_error:
            return (
                f"DCM {error:.3f} m from its plan (more than sim.fall_dcm_error "
                f"= {self.fall_dcm_error:g} m): diverged"
            )
        return None

    def explain_fall(self, detail: str, criterion: bool) -> tuple[str, str]:
        """``(cause, reason)`` of a fall: the point mass's only fall criterion is divergence."""
        return ("dcm_diverged" if criterion else "solver"), detail

    def register_channels(self, recorder) -> None:
        pass

    def record(self, recorder, tick: int) -> None:
        pass

    def close(self) -> None:
        pass
