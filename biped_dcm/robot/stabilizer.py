"""The stabiliser of the position joint level: how a robot whose joints follow position
setpoints realises a commanded ZMP (numpy only, no robot model).

A position-controlled robot is kinematic: the ground reaction is whatever its commanded
motion demands. So the ZMP command is turned into motion, and the sole force sensors
close the loop on what the ground actually did:

- :class:`ComReference` (COM admittance): the COM reference moves as the linear inverted
  pendulum driven by the commanded ZMP, ``c'' = w^2 (c - p)``, the ZMP shifted against
  the measured ZMP error, ``p = p_cmd - k_zmp (p_meas - p_cmd)``: a CoP that lands ahead
  of the command accelerates the COM forward, which moves the realised ZMP back
  (``p_realised = c - c''/w^2``). Integrated exactly over each tick.
- :class:`ForceDifference` (double support): the relative height of the two soles is
  an admittance on the error of the difference of their vertical loads, so that the
  load passes from one foot to the other as the command asks, whatever millimetres the
  heights are off. The asked split is :func:`load_share` of the commanded ZMP.
- :class:`AnkleAdmittance` (single support): the stance sole's roll and pitch setpoint
  is an admittance on its CoP error: the sole is asked to turn towards where the CoP
  must go, so the stiff ankle servo presses that edge down.

The two admittances share one law, :class:`LeakyAdmittance`:
``x' = gain * error - x / leak``, clamped to ``+-limit``, integrated exactly for an
error held over the tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class LeakyAdmittance:
    """``x' = gain * e - x / leak``, ``|x| <= limit`` (elementwise), from ``x = 0``.

    For an error ``e`` held constant the state goes to ``gain * leak * e`` with time
    constant ``leak``: ``x(t) = x_inf + (x(0) - x_inf) exp(-t / leak)``; each
    :meth:`update` takes that exact step over ``dt`` and then clamps.

    Args:
        gain: admittance [state unit per error unit and second].
        leak: time constant of the return to zero [s] (> 0).
        limit: largest ``|x|`` [state unit].
        size: number of components.
    """

    def __init__(self, gain: float, leak: float, limit: float, size: int = 1) -> None:
        if not leak > 0.0:
            raise ValueError(f"leak must be > 0 s (got {leak!r})")
        self.gain = gain
        self.leak = leak
        self.limit = limit
        self.x = np.zeros(size)

    def update(self, error, dt: float) -> np.ndarray:
        """Advance by ``dt`` [s] with ``error`` held; returns the state (its buffer)."""
        decay = math.exp(-dt / self.leak)
        x_inf = self.gain * self.leak * np.asarray(error, dtype=float)
        self.x[:] = np.clip(x_inf + (self.x - x_inf) * decay, -self.limit, self.limit)
        return self.x

    def relax(self, dt: float) -> np.ndarray:
        """Advance by ``dt`` with no error (the state leaks back to zero)."""
        return self.update(np.zeros_like(self.x), dt)


class ComReference:
    """The COM reference (horizontal, world frame): the LIP driven by the commanded ZMP,
    with the COM admittance on the measured ZMP error (module doc).

    Args:
        omega: the LIP's natural frequency [1/s].
        k_zmp: COM admittance gain [-] (0: the LIP of the command alone).
        com, com_vel: the initial state (2,) [m, m/s].
    """

    def __init__(self, omega: float, k_zmp: float, com, com_vel) -> None:
        self.omega = omega
        self.k_zmp = k_zmp
        self.com = np.array(com[:2], dtype=float)
        self.com_vel = np.array(com_vel[:2], dtype=float)
        self.zmp = self.com.copy()  # the LIP's ZMP of the last update

    def update(self, zmp_cmd, zmp_meas, dt: float) -> np.ndarray:
        """Advance by ``dt`` [s]: ``zmp_cmd`` (2,) [m] the commanded ZMP, ``zmp_meas`` the
        measured one (NaN: none, no admittance). Returns the reference COM (its buffer).

        Exact for the ZMP held over the tick: with ``a = c - p``,
        ``c(dt) = p + a cosh(w dt) + c'/w sinh(w dt)``,
        ``c'(dt) = a w sinh(w dt) + c' cosh(w dt)``.
        """
        p = np.asarray(zmp_cmd, dtype=float)[:2].copy()
        meas = np.asarray(zmp_meas, dtype=float)[:2]
        if not np.isnan(meas).any():
            p -= self.k_zmp * (meas - p)
        w = self.omega
        ch, sh = math.cosh(w * dt), math.sinh(w * dt)
        a = self.com - p
        self.com[:] = p + a * ch + self.com_vel / w * sh
        self.com_vel[:] = a * w * sh + self.com_vel * ch
        self.zmp[:] = p
        return self.com


def load_share(zmp, foot_a, foot_b) -> float:
    """The share [0, 1] of the vertical load the command asks of foot ``b``: where the
    ZMP (2,) lies along the segment from sole centre ``a`` to sole centre ``b`` (its
    projection, clamped; 0.5 when the centres coincide)."""
    a = np.asarray(foot_a, dtype=float)[:2]
    d = np.asarray(foot_b, dtype=float)[:2] - a
    n2 = float(d @ d)
    if n2 < 1e-12:
        return 0.5
    s = float((np.asarray(zmp, dtype=float)[:2] - a) @ d) / n2
    return min(1.0, max(0.0, s))


@dataclass(frozen=True)
class ForceDifferenceGains:
    """Gains of :class:`ForceDifference`: ``gain`` [m/(N s)], ``leak`` [s], ``limit`` [m]."""

    gain: float = 1.0e-4
    leak: float = 0.2
    limit: float = 0.02


class ForceDifference:
    """Foot force-difference control: ``dz`` = height of the left sole minus the right
    one's setpoint offset [m], from the vertical loads.

    ``dz' = gain ((f_l - f_r)_measured - (f_l - f_r)_asked) - dz / leak``: a left foot
    carrying less than asked is lowered (``dz`` < 0), which loads it. The asked loads
    split the measured total by :func:`load_share` of the commanded ZMP. Outside
    double support :meth:`relax` lets ``dz`` leak back to zero.
    """

    def __init__(self, gains: ForceDifferenceGains = ForceDifferenceGains()) -> None:
        self.law = LeakyAdmittance(gains.gain, gains.leak, gains.limit)

    @staticmethod
    def asked(zmp, left, right, total: float) -> tuple[float, float]:
        """The asked vertical loads ``(f_left, f_right)`` [N] of ``total`` [N] for the
        ZMP (2,) between the sole centres ``left``, ``right`` [m]."""
        share_right = load_share(zmp, left, right)
        return (1.0 - share_right) * total, share_right * total

    def update(self, zmp, left, right, fz_left: float, fz_right: float, dt: float) -> float:
        """One double-support tick: the measured loads ``fz_left``, ``fz_right`` [N]; the
        ZMP and sole centres as for :meth:`asked`. Returns ``dz`` [m]."""
        f_l, f_r = self.asked(zmp, left, right, fz_left + fz_right)
        error = (fz_left - fz_right) - (f_l - f_r)
        return float(self.law.update(error, dt)[0])

    def relax(self, dt: float) -> float:
        return float(self.law.relax(dt)[0])


@dataclass(frozen=True)
class AnkleGains:
    """Gains of :class:`AnkleAdmittance`: ``gain`` [rad/(m s)], ``leak`` [s], ``limit`` [rad]."""

    gain: float = 2.0
    leak: float = 0.3
    limit: float = 0.05


class AnkleAdmittance:
    """The stance sole's setpoint rotation ``(roll, pitch)`` [rad] from its CoP error.

    A CoP behind the asked one (x) needs the toe pressed down: pitch (about +y) grows
    with ``p_asked_x - p_measured_x``; a CoP right of the asked one (y) needs the left
    edge pressed down: roll (about +x) grows with ``p_measured_y - p_asked_y``.
    """

    def __init__(self, gains: AnkleGains = AnkleGains()) -> None:
        self.law = LeakyAdmittance(gains.gain, gains.leak, gains.limit, size=2)

    def update(self, cop_asked, cop_measured, dt: float) -> np.ndarray:
        """One tick; returns ``(roll, pitch)`` (its buffer). A NaN measured CoP relaxes."""
        d = np.asarray(cop_asked, dtype=float)[:2] - np.asarray(cop_measured, dtype=float)[:2]
        if np.isnan(d).any():
            return self.law.relax(dt)
        return self.law.update((-d[1], d[0]), dt)

    def relax(self, dt: float) -> np.ndarray:
        return self.law.relax(dt)


def tilt(roll: float, pitch: float) -> np.ndarray:
    """The rotation (3, 3) ``R_y(pitch) R_x(roll)`` (world frame, small angles)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return ry @ rx


class ComObserver:
    """A smooth estimate of the horizontal COM: the LIP driven by the ZMP asked of the
    feet, corrected towards the estimated COM (a Luenberger observer of bandwidth
    ``bandwidth``, critically damped)."""

    def __init__(self, omega: float, bandwidth: float, com, com_vel) -> None:
        self.lip = ComReference(omega, 0.0, com, com_vel)
        self.l1 = 2.0 * bandwidth
        self.l2 = bandwidth * bandwidth

    def update(self, zmp, com_meas, dt: float) -> np.ndarray:
        c = self.lip.update(zmp, (math.nan, math.nan), dt)
        e = np.asarray(com_meas, dtype=float)[:2] - c
        c += self.l1 * dt * e
        self.lip.com_vel += self.l2 * dt * e
        return c
