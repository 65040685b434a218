"""The stabiliser of the position joint level: how a robot whose joints follow position
setpoints realises a commanded ZMP (numpy only, no robot model).

With stiff servos holding every joint, the ground reaction is whatever the commanded
motion demands. The position joint level (:mod:`biped_dcm.backends.mujoco_position`)
therefore realises the ZMP command two ways, and these are their laws:

- :class:`ComReference` (the IK's COM target; COM admittance in double support): with
  both soles on the ground the legs form a closed chain and the COM moves only as the
  joints move it, so the COM reference moves as the linear inverted pendulum driven by
  the commanded ZMP, ``c'' = w^2 (c - p)``, the ZMP shifted against the measured ZMP error,
  ``p = p_cmd - k_zmp (p_meas - p_cmd)``: a CoP that lands ahead of the command
  accelerates the COM forward, which moves the realised ZMP back
  (``p_realised = c - c''/w^2``). Integrated exactly over each tick, and pulled
  towards the estimated COM state (:meth:`ComReference.pull`): the pendulum diverges,
  and a reference left to itself runs away from the robot.
- :func:`split_cop` (wrench distribution, double support): the CoP asked of the feet
  split into one CoP and one load share per sole; each sole's ankle is then driven to
  put its CoP there.
- :class:`ForceDifference` (double support): the relative height of the two soles is
  an admittance on the error of the difference of their vertical loads, so that a sole
  that carries less than its share (a late touch-down, a millimetre of height error) is
  lowered until it does. The asked split is :func:`load_share` of the commanded ZMP.
- :class:`CriticallyDamped`: a second-order filter whose velocity and acceleration
  are the smooth derivatives of a setpoint that carries the estimate's noise (the
  multibody offset of the position level is taken from them).

:class:`ForceDifference` integrates :class:`LeakyAdmittance`:
``x' = gain * error - x / leak``, clamped to ``+-limit``, integrated exactly for an
error held over the tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from biped_dcm.errors import InputError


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
            raise InputError(f"leak must be > 0 s (got {leak!r})")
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

    def pull(self, com, com_vel, rate: float, dt: float) -> np.ndarray:
        """Pull the state towards a measured one, ``com`` and ``com_vel`` (2,) [m, m/s],
        at ``rate`` [1/s] for ``dt`` [s]: ``x += (1 - exp(-rate dt)) (x_meas - x)``, the
        exact step of ``x' = rate (x_meas - x)`` with the measurement held (the LIP alone
        runs away from the robot at ``w`` wherever the two part). Returns the COM."""
        a = -math.expm1(-rate * dt)
        self.com += a * (np.asarray(com, dtype=float)[:2] - self.com)
        self.com_vel += a * (np.asarray(com_vel, dtype=float)[:2] - self.com_vel)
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


def split_cop(cop, foot_a, foot_b, half: tuple[float, float], margin: float):
    """The CoP ``cop`` (2,) [m] asked of two soles, split into one CoP per sole and the
    share of the vertical load each carries (wrench distribution).

    The shares are :func:`load_share`'s (where ``cop`` projects on the segment from sole
    centre ``a`` to sole centre ``b``); each sole's CoP is its centre moved by what is left,
    ``cop`` minus that projection, clamped to the sole's rectangle (half length and width
    ``half`` [m], world-aligned) shrunk by ``margin`` [m]. Without clamping the
    load-weighted mean of the two CoPs is ``cop`` itself.

    Returns:
        ``((cop_a (2,), share_a), (cop_b (2,), share_b))``, ``share_a + share_b = 1``.
    """
    a = np.asarray(foot_a, dtype=float)[:2]
    b = np.asarray(foot_b, dtype=float)[:2]
    share_b = load_share(cop, a, b)
    rest = np.asarray(cop, dtype=float)[:2] - (a + share_b * (b - a))
    reach = np.array([half[0] - margin, half[1] - margin])
    cop_a = a + np.clip(rest, -reach, reach)
    cop_b = b + np.clip(rest, -reach, reach)
    return (cop_a, 1.0 - share_b), (cop_b, share_b)


class CriticallyDamped:
    """A critically damped second-order filter, ``x'' = w^2 (u - x) - 2 w x'``
    (elementwise), integrated exactly for the input ``u`` held over each tick.

    It follows its input with a lag of ``2 / w`` and gives the smooth velocity ``x'``
    and acceleration ``x''`` of it: the input's tick-to-tick noise reaches the velocity
    attenuated by about ``w dt`` and the acceleration by ``(w dt)^2``, where a
    difference quotient would amplify it by ``1 / dt`` and ``1 / dt^2``.

    The state is kept as the error ``e = x - u`` and its rate, so that a caller on a
    manifold (a configuration with a quaternion) can give ``e`` in the tangent space at
    ``u`` (:meth:`step`). With ``u`` held, ``e(t) = (e0 + (v0 + w e0) t) exp(-w t)`` and
    ``e'(t) = (v0 - w (v0 + w e0) t) exp(-w t)``.

    Args:
        omega: the filter's frequency ``w`` [1/s] (> 0).
    """

    def __init__(self, omega: float) -> None:
        if not omega > 0.0:
            raise InputError(f"omega must be > 0 1/s (got {omega!r})")
        self.omega = omega

    def step(self, e, v, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One tick from the error ``e = x - u`` and the rate ``v = x'`` (input held):
        returns ``(e, v, a)``, ``e`` and ``v`` after ``dt`` [s] and ``a`` the mean
        acceleration over the tick, ``(v(dt) - v) / dt`` (the acceleration at the end of
        the tick would carry the input's staircase: ``w^2`` times its step)."""
        w = self.omega
        e = np.asarray(e, dtype=float)
        v = np.asarray(v, dtype=float)
        decay = math.exp(-w * dt)
        b = v + w * e
        e_new = (e + b * dt) * decay
        v_new = (v - w * b * dt) * decay
        return e_new, v_new, (v_new - v) / dt
