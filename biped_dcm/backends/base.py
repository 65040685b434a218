"""The interface every simulation backend implements.

The closed loop (:mod:`biped_dcm.loop`) knows nothing of MuJoCo or of the point
mass: it observes, asks the controller for a ZMP, clamps it to the support the
backend reports, and hands it back with the push force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from biped_dcm.pushes import TickPush
from biped_dcm.support import SupportPolygon


@dataclass
class Measurement:
    """What the backend measured at the start of a tick.

    Attributes:
        t: simulation time [s].
        com: whole-body COM ``(3,)`` [m], world frame.
        com_vel: its velocity ``(3,)`` [m/s].
        dcm: measured DCM ``(2,)`` [m], ``com + com_vel / omega`` (horizontal).
        cop: measured centre of pressure ``(2,)`` [m]; NaN when no foot is loaded.
    """

    t: float
    com: np.ndarray
    com_vel: np.ndarray
    dcm: np.ndarray
    cop: np.ndarray


class Backend(Protocol):
    """A world the loop can run the DCM controllers in."""

    name: str
    dt: float

    def observe(self) -> Measurement:
        """Sense and estimate the state at the current time (the tick's first step: it
        may update the backend's own view of the world, e.g. which feet are in stance)."""

    def measure(self) -> Measurement:
        """The last :meth:`observe`'s state (a read: no side effects)."""

    def truth(self) -> Measurement:
        """The true state at the last :meth:`observe` (a read), to judge the run and to
        record it: never given to the controller. On a backend that measures exactly
        it is :meth:`measure`'s."""

    def support_polygon(self) -> SupportPolygon:
        """The polygon the ZMP can be realised in right now."""

    def advance(self, zmp: np.ndarray, push: TickPush) -> None:
        """Realise ``zmp`` ``(2,)`` [m] for one tick with the tick's pushes applied (as the
        loop's :class:`~biped_dcm.pushes.PushSchedule` gives them; never recomputed).

        A backend may also have ``want_zmp(wanted)``: the loop then gives it, before
        :meth:`advance`, the controller's ZMP before the support-polygon clamp (the robot's
        CMP strategy asks the body's angular momentum for the difference). And
        ``landed_position(side)``: where its ``side`` foot last landed as it knows it
        ((2,) [m], from its own sensors), which step adjustment then works from instead of
        the footprint (:meth:`~biped_dcm.stepping.stage.SteppingStage.update`)."""

    def fall_reason(self) -> str | None:
        """Why the robot is deemed fallen, or ``None``."""

    def register_channels(self, recorder) -> None:
        """Ask the recorder for any backend-specific buffers."""

    def record(self, recorder, tick: int) -> None:
        """Write backend-specific buffers for this tick."""

    def close(self) -> None:
        """Release resources."""
