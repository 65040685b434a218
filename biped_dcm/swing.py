"""Swing-foot trajectory: cubic splines between two footprints (docs/design.md#swing-foot).

Pure numpy. Between lift-off and touch-down the swing sole follows cubic splines
(clamped: zero velocity at both ends; :class:`ClampedCubicSpline`, the coefficients of
``scipy.interpolate.CubicSpline(..., bc_type="clamped")``, which the tests compare):

- horizontally, one cubic from the start to the end footprint (x and y together);
- vertically, through the start height, a mid-swing knot at
  max(start_z, end_z) + clearance, and the end height.

With equal start and end heights the vertical spline is symmetric and its maximum is
the mid-swing knot itself; with unequal heights the curve peaks a little above the
knot, slightly off mid-swing (about 5 mm higher for a 0.1 m height change and 0.05 m
clearance), and it does not dip below the lower end (checked for height changes up to
0.3 m). Before ``t_start`` the sole rests at ``start``, after the end at ``end``; the
acceleration jumps at lift-off and touch-down (a clamped cubic spline fixes the
velocity, not the acceleration, at its ends).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from biped_dcm.checks import finite_point
from biped_dcm.checks import finite_scalar as _finite
from biped_dcm.errors import SwingError

#: Share of the swing time in which the sole moves horizontally (the torque joint
#: level's swings, and the step adapter's model of them).
SWING_HORIZONTAL_FRACTION = 0.85
#: A re-aimed swing ends its horizontal motion no sooner than this share of the time
#: left (:class:`RetargetedSwing`; the step adapter's speed bound counts the same).
RETARGET_MIN_SHARE = 0.5


class SwingSample(NamedTuple):
    """Swing-sole reference at one instant, world frame.

    Attributes:
        position: sole position ``(3,)`` [m].
        velocity: ``(3,)`` [m/s].
        acceleration: ``(3,)`` [m/s^2].
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class SwingTrajectory:
    """Cubic-spline swing of a sole from ``start`` to ``end``.

    Args:
        start: sole position at lift-off ``(3,)`` [m].
        end: sole position at touch-down ``(3,)`` [m].
        t_start: lift-off time [s].
        duration: swing duration [s], > 0.
        clearance: height of the mid-swing knot above the higher of the two ends
            [m], >= 0.
        horizontal_fraction: the horizontal motion ends after this fraction of the
            swing, in (0, 1]; with < 1 the sole arrives over its footprint and comes
            down vertically, so a touch-down a little early still lands on target.

    Attributes:
        start, end: ``(3,)`` [m] (read-only copies).
        t_start: [s]. duration: [s]. t_end: t_start + duration [s].
        clearance: [m]. apex_height: max(start_z, end_z) + clearance [m], reached at
            mid-swing.
        horizontal: the x-y :class:`ClampedCubicSpline` of local time [s].
        vertical: the z :class:`ClampedCubicSpline` of local time [s].

    Raises:
        SwingError: wrong shapes, non-finite input, ``duration <= 0``, ``clearance < 0``.
    """

    def __init__(
        self,
        start: np.ndarray,
        end: np.ndarray,
        t_start: float,
        duration: float,
        clearance: float,
        horizontal_fraction: float = 1.0,
    ) -> None:
        p0 = _as_position(start, "start")
        p1 = _as_position(end, "end")
        t0 = _finite(t_start, "t_start", SwingError)
        d = _finite(duration, "duration", SwingError)
        if d <= 0.0:
            raise SwingError(f"swing duration must be > 0 [s], got {d}", "duration")
        h = _finite(clearance, "clearance", SwingError)
        if h < 0.0:
            raise SwingError(f"swing clearance must be >= 0 [m], got {h}", "clearance")
        p0.setflags(write=False)
        p1.setflags(write=False)
        self.start = p0
        self.end = p1
        self.t_start = t0
        self.duration = d
        self.t_end = t0 + d
        self.clearance = h
        self.apex_height = max(p0[2], p1[2]) + h
        f = _finite(horizontal_fraction, "horizontal_fraction", SwingError)
        if not 0.0 < f <= 1.0:
            msg = f"swing horizontal_fraction must be in (0, 1], got {f}"
            raise SwingError(msg, "horizontal_fraction")
        self.horizontal_fraction = f
        self._h_end = f * d
        self.horizontal = ClampedCubicSpline([0.0, self._h_end], np.stack([p0[:2], p1[:2]]))
        self.vertical = ClampedCubicSpline([0.0, 0.5 * d, d], [p0[2], self.apex_height, p1[2]])
        # Piecewise-polynomial coefficients for cheap evaluation at 1 kHz, as plain floats
        # (a handful of scalar products: several times faster than numpy's):
        # horizontal (4 coefficients x 2 axes) over one interval, vertical (4) over two.
        self._ch = [tuple(row) for row in self.horizontal.c[:, 0, :].T.tolist()]
        self._cv = [tuple(col) for col in self.vertical.c.T.tolist()]
        self._end_xy = tuple(p1[:2].tolist())
        self._half = 0.5 * d

    def sample(self, t: float) -> SwingSample:
        """Sole position, velocity and acceleration at time ``t`` [s]."""
        tau = t - self.t_start
        if tau <= 0.0:
            return SwingSample(self.start.copy(), np.zeros(3), np.zeros(3))
        if tau >= self.duration:
            return SwingSample(self.end.copy(), np.zeros(3), np.zeros(3))
        s = tau
        pos, vel, acc = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for axis in (0, 1):
            if s >= self._h_end:  # horizontal motion done: hold (velocity 0, acceleration 0)
                pos[axis] = self._end_xy[axis]
                continue
            a, b, c, e = self._ch[axis]  # a s^3 + b s^2 + c s + e
            pos[axis] = ((a * s + b) * s + c) * s + e
            vel[axis] = (3.0 * a * s + 2.0 * b) * s + c
            acc[axis] = 6.0 * a * s + 2.0 * b
        if tau < self._half:
            a, b, c, e = self._cv[0]
            u = tau
        else:
            a, b, c, e = self._cv[1]
            u = tau - self._half
        pos[2] = ((a * u + b) * u + c) * u + e
        vel[2] = (3.0 * a * u + 2.0 * b) * u + c
        acc[2] = 6.0 * a * u + 2.0 * b
        return SwingSample(np.array(pos), np.array(vel), np.array(acc))

    def __repr__(self) -> str:
        return (
            f"SwingTrajectory(start={self.start.tolist()}, end={self.end.tolist()}, "
            f"t_start={self.t_start}, duration={self.duration}, clearance={self.clearance})"
        )


class ClampedCubicSpline:
    """The cubic spline through two or three knots with zero slope at both ends.

    The slopes at the knots: 0 at the ends; at a middle knot the one that makes the
    second derivative continuous there, ``s_1 = 3 (h_1 m_0 + h_0 m_1) / (2 (h_0 + h_1))``
    (``h`` the intervals, ``m`` the chords' slopes). Each interval is then the cubic
    Hermite polynomial of its end values and slopes. The arithmetic is that of
    ``scipy.interpolate.CubicSpline(x, y, bc_type="clamped")`` (its tridiagonal solve
    reduces to that division when no row interchange is needed, intervals up to 1 s
    long), so the coefficients equal scipy's (tests/test_swing.py).

    Args:
        x: ``(k,)`` increasing knots, k = 2 or 3. y: ``(k, ...)`` values.

    Raises:
        SwingError: other knots (also when called with a derivative order beyond 3).

    Attributes:
        x: the knots (k,). c: ``(4, k - 1, ...)`` coefficients, highest power first, of
            ``t - x[i]`` on interval i (scipy's ``PPoly.c`` layout).
    """

    def __init__(self, x, y) -> None:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.shape[0] not in (2, 3) or y.shape[0] != x.shape[0]:
            raise SwingError(f"2 or 3 knots and as many values expected, got {x}, {y.shape}", "x")
        dx = np.diff(x)
        if not np.all(dx > 0.0):
            raise SwingError(f"knots must increase, got {x}", "x")
        dxr = dx.reshape((dx.shape[0],) + (1,) * (y.ndim - 1))
        slope = np.diff(y, axis=0) / dxr
        s = np.zeros_like(y)
        if x.shape[0] == 3:
            s[1] = 3 * (dxr[1] * slope[0] + dxr[0] * slope[1]) / (2 * (dx[0] + dx[1]))
        t = (s[:-1] + s[1:] - 2 * slope) / dxr
        self.x = x
        self.c = np.stack((t / dxr, (slope - s[:-1]) / dxr - t, s[:-1], y[:-1]))

    def __call__(self, t, nu: int = 0) -> np.ndarray:
        """The spline's ``nu``-th derivative (0 to 3) at ``t`` (scalar or ``(m,)``), shaped
        ``t.shape + y.shape[1:]``; outside the knots, the end intervals' polynomials."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.x.shape[0] - 2)
        u = (t - self.x[i]).reshape(t.shape + (1,) * (self.c.ndim - 2))
        a, b, c, e = self.c[:, i]
        if nu == 0:
            return ((a * u + b) * u + c) * u + e
        if nu == 1:
            return (3.0 * a * u + 2.0 * b) * u + c
        if nu == 2:
            return 6.0 * a * u + 2.0 * b
        if nu == 3:
            return 6.0 * a + 0.0 * u
        raise SwingError(f"derivative order nu = {nu} must be 0 to 3", "nu")


def _as_position(value: object, name: str) -> np.ndarray:
    return finite_point(value, name, (3,), "a (3,) position [m]", SwingError)


def _hermite(p0, v0, p1, v1, h: float) -> tuple:
    """Coefficients ``(a, b, c, d)`` of the cubic a s^3 + b s^2 + c s + d on [0, h] from
    value/slope ``p0, v0`` to ``p1, v1`` (scalars or arrays)."""
    dp = p1 - p0
    a = (v0 + v1) / h**2 - 2.0 * dp / h**3
    b = 3.0 * dp / h**2 - (2.0 * v0 + v1) / h
    return a, b, v0, p0


class RetargetedSwing:
    """A swing re-aimed mid-flight at a new footprint and touch-down time (step
    adjustment, docs/stepping.md), smooth: position and velocity continuous where it
    starts.

    From the sole's position and velocity at ``t_now`` (from the swing it replaces):

    - horizontally, one cubic Hermite to ``end`` with zero velocity, done at the same
      fraction of the (re-timed) swing as the original (``horizontal_fraction``), but
      no sooner than halfway through the time left;
    - vertically, a Hermite cubic to the apex height with zero velocity at the middle
      of the re-timed swing, then down to ``end``'s height (zero velocity); past that
      middle, straight down to it.

    Args:
        previous: the swing being re-aimed (:class:`SwingTrajectory` or this class).
        t_now: when [s], inside the previous swing.
        end: new touch-down position ``(3,)`` [m].
        t_end: new touch-down time [s], > ``t_now``.

    Attributes: those of :class:`SwingTrajectory` (``start`` is the lift-off position,
    ``t_start`` the lift-off time).
    """

    def __init__(self, previous, t_now: float, end: np.ndarray, t_end: float) -> None:
        p1 = _as_position(end, "end")
        t_now = _finite(t_now, "t_now", SwingError)
        t_end = _finite(t_end, "t_end", SwingError)
        if not t_end > t_now:
            raise SwingError(f"re-aimed touch-down {t_end} must be after t_now {t_now}", "t_end")
        now = previous.sample(t_now)
        self.start = previous.start
        self.end = p1
        self.end.setflags(write=False)
        self.t_start = previous.t_start
        self.t_end = t_end
        self.duration = t_end - self.t_start
        self.clearance = previous.clearance
        self.apex_height = previous.apex_height
        self.horizontal_fraction = getattr(previous, "horizontal_fraction", 1.0)
        self._t0 = t_now
        left = t_end - t_now
        h_end = max(
            self.t_start + self.horizontal_fraction * self.duration,
            t_now + RETARGET_MIN_SHARE * left,
        )
        self._h = min(h_end, t_end) - t_now
        self._ch = _hermite(now.position[:2], now.velocity[:2], p1[:2], np.zeros(2), self._h)
        mid = self.t_start + 0.5 * self.duration
        z0, vz0 = float(now.position[2]), float(now.velocity[2])
        if mid - t_now > 1e-3:
            self._knots = (mid - t_now, t_end - mid)
            self._cv = (
                _hermite(z0, vz0, self.apex_height, 0.0, mid - t_now),
                _hermite(self.apex_height, 0.0, float(p1[2]), 0.0, t_end - mid),
            )
        else:
            self._knots = (left,)
            self._cv = (_hermite(z0, vz0, float(p1[2]), 0.0, left),)

    @property
    def horizontal_end(self) -> float:
        """When the re-aimed sole's horizontal motion ends [s] (it is at ``end``'s x, y
        from then on)."""
        return self._t0 + self._h

    def sample(self, t: float) -> SwingSample:
        """Sole position, velocity and acceleration at ``t`` [s] (before ``t_now`` the
        values at ``t_now``; after the touch-down, ``end`` at rest)."""
        s = max(t - self._t0, 0.0)
        if t >= self.t_end:
            return SwingSample(self.end.copy(), np.zeros(3), np.zeros(3))
        pos, vel, acc = np.zeros(3), np.zeros(3), np.zeros(3)
        if s >= self._h:
            pos[:2] = self.end[:2]
        else:
            a, b, c, d = self._ch
            pos[:2] = ((a * s + b) * s + c) * s + d
            vel[:2] = (3.0 * a * s + 2.0 * b) * s + c
            acc[:2] = 6.0 * a * s + 2.0 * b
        u = s
        piece = 0
        if len(self._knots) == 2 and s >= self._knots[0]:
            u, piece = s - self._knots[0], 1
        a, b, c, d = self._cv[piece]
        pos[2] = ((a * u + b) * u + c) * u + d
        vel[2] = (3.0 * a * u + 2.0 * b) * u + c
        acc[2] = 6.0 * a * u + 2.0 * b
        return SwingSample(pos, vel, acc)
