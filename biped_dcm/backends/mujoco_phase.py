"""Which feet carry the robot: the support phase of each tick, and the weight shift
before t = 0.

:class:`SupportPhase` is updated once a tick, in an explicit step
(:meth:`SupportPhase.update`, from the estimate): the step running, the feet the joint
level treats as stance (a swing foot that lands early becomes a stance foot: latched;
one still in the air when its step ends stays out of stance until it is down,
:meth:`SupportPhase.landing_late`),
where each foot landed (its pose becomes the stance reference) and the support polygon
of those feet. Reading it (:attr:`SupportPhase.current`, :meth:`SupportPhase.polygon`)
changes nothing.

:class:`WeightShift` is the phase before the run: both feet in stance, the DCM moved
from between the feet to the plan's start value by a ZMP law of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from biped_dcm.backends.mujoco_estimate import Estimate, Estimator
from biped_dcm.gait import SIDES, GaitSchedule, StepContacts
from biped_dcm.support import SupportPolygon, convex_polygon, sole_corners

#: [N] vertical force on a swinging foot late in its swing that counts as touch-down.
TOUCHDOWN_FORCE = 30.0
#: A swing foot can touch down early once this fraction of its swing time has passed.
EARLY_TOUCHDOWN_FRACTION = 0.7
#: [m] ... and only once its sole's lowest corner is estimated this close to the floor
#: (the support sole's landed height): the ankle's force sensor also reads the foot's own
#: inertia, over TOUCHDOWN_FORCE when a fast swing decelerates (a swing re-timed by step
#: adjustment read 30 N with the sole 45 mm up).
EARLY_TOUCHDOWN_HEIGHT = 0.01
BOTH_FEET = tuple(SIDES)


def late_in_swing(step: StepContacts | None, t: float) -> bool:
    """Whether ``step``'s swing foot is past :data:`EARLY_TOUCHDOWN_FRACTION` of its
    swing at ``t`` [s] (from then on a load on it is a landing)."""
    if step is None or t < step.t_liftoff:
        return False
    frac = (t - step.t_liftoff) / max(step.t_touchdown - step.t_liftoff, 1e-9)
    return frac > EARLY_TOUCHDOWN_FRACTION


@dataclass(frozen=True)
class Support:
    """The support of one tick.

    Attributes:
        step: the step running (``None``: after the plan, or in the weight shift).
        stance: the feet the joint level treats as stance.
        changed: ``stance`` differs from the previous tick's (a contact switch).
    """

    step: StepContacts | None
    stance: tuple[str, ...]
    changed: bool = False

    @property
    def landing_late(self) -> str | None:
        """The foot landing late (:meth:`SupportPhase.landing_late`): the step's support
        foot while it is out of stance in the step's double support, else ``None``."""
        step = self.step
        return step.support if step is not None and step.support not in self.stance else None


#: The support of the weight shift: both feet, no step.
DOUBLE_SUPPORT = Support(None, BOTH_FEET)


class SupportPhase:
    """The gait's support, tick by tick (see the module doc).

    Args:
        gait: the contact schedule.
        sole_size: (length, width) of a sole [m].

    Attributes:
        current: the support of the tick (after :meth:`update`).
        landed: world pose of each foot where it last landed.
        landed_arrays: the same as (rotation (3, 3), translation (3,)) arrays.
        touchdowns: ``(t, side, step index, landed position (3,), planned (2,))`` of each
            landing during the run.
    """

    def __init__(self, gait: GaitSchedule, sole_size: tuple[float, float]) -> None:
        self.gait = gait
        self.sole_size = sole_size
        self.current = Support(None, BOTH_FEET)
        self.landed: dict[str, pin.SE3] = {}
        self.landed_arrays: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.touchdowns: list[tuple] = []
        self._in_contact = {s: True for s in SIDES}
        self._touched_step = -1
        self._down_step = -1  # the step whose support foot is known to be down
        self._polygon: SupportPolygon | None = None
        self._polygon_key = None

    def land(self, side: str, pose: pin.SE3) -> None:
        """``side`` stands at ``pose`` (its new stance reference)."""
        self.landed[side] = pose
        self.landed_arrays[side] = (pose.rotation.copy(), pose.translation.copy())

    def update(self, t: float, est: Estimate, estimator: Estimator) -> Support:
        """The support at time ``t`` [s]; records the feet that land now (their pose from
        ``estimator``)."""
        step, stance = self._stance(t, est.foot_fz, estimator)
        cur = self.current
        if step is not cur.step or stance != cur.stance or cur.changed:
            self.current = Support(step, stance, stance != cur.stance)  # else: as it was
        for side in SIDES:
            now = side in stance
            if now and not self._in_contact[side]:
                pose = estimator.sole_pose(side)
                self.land(side, pose)
                # Early touch-down: the swing foot of the running step. At a step switch:
                # the new support foot, i.e. the previous step's swing. After the plan:
                # the last swing, landing beside the last footprint.
                if step is None:
                    index, planned = len(self.gait.steps) - 1, self.gait.final_feet[side]
                elif side == step.swing:
                    index, planned = step.index, step.swing_to
                else:
                    index, planned = step.index - 1, step.support_xy
                self.touchdowns.append((t, side, index, pose.translation.copy(), planned))
            self._in_contact[side] = now
        return self.current

    def _stance(
        self, t: float, foot_fz: np.ndarray, estimator: Estimator
    ) -> tuple[StepContacts | None, tuple]:
        """The current step and the feet the QP treats as stance."""
        step = self.gait.step_at(t)
        if step is None:
            return None, BOTH_FEET
        if t < step.t_liftoff:
            if self.landing_late(step, foot_fz, estimator):
                return step, (step.swing,)
            return step, (step.support, step.swing)
        if self._touched_step == step.index:
            return step, (step.support, step.swing)
        # Early touch-down: the swing foot carries load late in its swing. Latched: a
        # landing foot that bounces stays a stance foot for the QP.
        if (
            late_in_swing(step, t)
            and foot_fz[SIDES.index(step.swing)] > TOUCHDOWN_FORCE
            and self._low(step.swing, step.support, estimator)
        ):
            self._touched_step = step.index
            return step, (step.support, step.swing)
        return step, (step.support,)

    def landing_late(self, step: StepContacts, foot_fz: np.ndarray, estimator: Estimator) -> bool:
        """In ``step``'s double support: whether its support foot, the last step's swing
        foot, is still in the air (a late landing). It is down once it has landed early
        (late in the last swing), carries more than :data:`TOUCHDOWN_FORCE`, or its sole's
        lowest corner is estimated within :data:`EARLY_TOUCHDOWN_HEIGHT` of the other
        sole's landed height; latched for the step. Until then the other foot stands
        alone and the late foot goes on down
        (:class:`~biped_dcm.backends.mujoco_targets.Targets`), so that the joint level
        does not hold a sole in the air as a stance sole. Only within the double support:
        from the step's lift-off on its support foot is taken as down, as the plan has
        it."""
        if self._down_step == step.index:
            return False
        side = step.support
        if (
            step.index == 0
            or self._touched_step == step.index - 1
            or foot_fz[SIDES.index(side)] > TOUCHDOWN_FORCE
            or self._low(side, step.swing, estimator)
        ):
            self._down_step = step.index
            return False
        return True

    def _low(self, side: str, standing: str, estimator: Estimator) -> bool:
        """The ``side`` sole's lowest corner is estimated within EARLY_TOUCHDOWN_HEIGHT of
        the ``standing`` sole's landed height."""
        pose = estimator.sole_pose(side)
        hx, hy = 0.5 * self.sole_size[0], 0.5 * self.sole_size[1]
        r = pose.rotation
        low = float(pose.translation[2]) - abs(r[2, 0]) * hx - abs(r[2, 1]) * hy
        return low - float(self.landed[standing].translation[2]) <= EARLY_TOUCHDOWN_HEIGHT

    def polygon(self) -> SupportPolygon:
        """The support polygon of the current stance feet, where they landed."""
        step, stance = self.current.step, self.current.stance
        key = (step.index if step else -1, stance)
        if key != self._polygon_key or self._polygon is None:
            self._polygon = self.polygon_of(stance)
            self._polygon_key = key
        return self._polygon

    def polygon_of(self, stance: tuple[str, ...]) -> SupportPolygon:
        """The support polygon of the soles ``stance`` where they landed."""
        length, width = self.sole_size
        pts = []
        for side in stance:
            pose = self.landed[side]
            yaw = math.atan2(pose.rotation[1, 0], pose.rotation[0, 0])
            pts.append(sole_corners(pose.translation[:2], yaw, length, width))
        return SupportPolygon(convex_polygon(np.vstack(pts)) if len(pts) > 1 else pts[0])


class WeightShift:
    """The phase before t = 0: standing on both feet, the DCM moves along a minimum-jerk
    path from ``dcm0`` to ``dcm_start`` in ``duration`` [s], then holds there for
    :attr:`SETTLE` s. Simulated, not part of the run's timeline.

    The ZMP law: feed-forward of the target's motion plus a proportional DCM feedback
    (:attr:`GAIN`), clamped into the double support ``polygon`` with :attr:`MARGIN`.
    """

    SETTLE = 0.5  # [s]
    GAIN = 3.0  # the DCM error decays at (GAIN - 1) omega, about 10 1/s on the robot
    MARGIN = 0.01  # [m]

    def __init__(
        self,
        dcm0: np.ndarray,
        dcm_start: np.ndarray,
        duration: float,
        dt: float,
        omega: float,
        polygon: SupportPolygon,
    ) -> None:
        self.dcm0, self.dcm_start = dcm0, dcm_start
        self.duration, self.dt, self.omega = duration, dt, omega
        self.polygon = polygon
        self.ticks = int(round((duration + self.SETTLE) / dt))

    def zmp(self, i: int, dcm: np.ndarray) -> np.ndarray:
        """The ZMP command of tick ``i`` of the shift at the estimated ``dcm`` (2,) [m]."""
        s = min(1.0, i * self.dt / self.duration)
        blend = s * s * s * (10 - 15 * s + 6 * s * s)  # minimum jerk 0 -> 1
        dblend = (30 * s * s - 60 * s**3 + 30 * s**4) / self.duration if s < 1 else 0.0
        target = self.dcm0 + blend * (self.dcm_start - self.dcm0)
        target_vel = dblend * (self.dcm_start - self.dcm0)
        zmp = target - target_vel / self.omega + self.GAIN * (dcm - target)
        return self.polygon.clamp(zmp, self.MARGIN).zmp
