"""The kinematic-inertial estimator's constants, each with why it has its value, and its
small laws (debouncing in ticks, the velocity fusion's weight, the level frame of a sole).
The filter itself: :mod:`biped_dcm.sensing.estimator` (compiled) and
:mod:`biped_dcm.sensing.estimator_reference` (numpy), which both read these.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ANCHOR_LOAD_RATIO",
    "CONTACT_DEBOUNCE_OFF",
    "CONTACT_DEBOUNCE_ON",
    "CONTACT_OFF",
    "CONTACT_ON",
    "COP_MIN_LOAD",
    "KI_ACCEL",
    "KI_KINEMATIC",
    "KP_ACCEL",
    "KP_KINEMATIC",
    "VELOCITY_FUSION_TAU",
    "debounce_ticks",
    "fusion_weight",
    "level_rotation",
]

#: Contact detection on the vertical load of a foot [N] (hysteresis: on above
#: ``CONTACT_ON``, off below ``CONTACT_OFF``). The robot weighs ~260 N: 40 N is a sixth of
#: it, well above the F/T noise (0.5 N) and the few newtons a swinging foot's own inertia
#: reads, and still early in a landing's load ramp; 15 N leaves a margin over the same
#: inertia for the lift-off.
CONTACT_ON = 40.0
CONTACT_OFF = 15.0
#: Debouncing [s]: a foot enters contact once its load has stayed above ``CONTACT_ON`` for
#: ``CONTACT_DEBOUNCE_ON`` and leaves it once its load has stayed below ``CONTACT_OFF`` for
#: ``CONTACT_DEBOUNCE_OFF``, rounded to whole ticks of the estimator's ``dt`` (10 and 3
#: ticks at 1 ms). A landing foot bounces: in the section-4 walk its first touches carry
#: over 40 N for 1-3 ms and then leave the floor again, for some 30 ms (MuJoCo's sole
#: contact forces, the same at a 1 ms and a 0.5 ms tick); 10 ms rejects those spikes and
#: costs the landing 10 ms. 3 ms rejects a single noisy sample below 15 N and still
#: ends a lifting foot's contact within 3 ms of its load falling away.
CONTACT_DEBOUNCE_ON = 0.010
CONTACT_DEBOUNCE_OFF = 0.003
#: The anchor passes to the other foot in contact once it carries this many times the
#: anchor's vertical load. Each handover freezes that instant's kinematic error (encoder
#: noise and rounding times the legs' lever, ~0.1-0.3 mm) into the new anchor, so the
#: error of the base position is a random walk over the handovers. Handing over at the
#: first tick the other load is larger made the anchor pass back and forth hundreds of
#: times in the double supports of a walk (the two loads cross each other in their
#: noise and the robot's sway: ~300 handovers in the section-4 walk at a 0.5 ms tick
#: closed on the estimate, 2-6 mm of drift); with the ratio 2 (two thirds of the weight)
#: it passes about once a step (7-9 times in that walk).
ANCHOR_LOAD_RATIO = 2.0
#: A foot's F/T counts in the CoP and the ground force above this vertical load [N] (a
#: swinging foot's own inertia reads a few newtons).
COP_MIN_LOAD = 10.0
#: Orientation filter gains [1/s]: towards the anchor leg's kinematics, towards the
#: accelerometer (only with no foot in contact), and the bias integrators [1/s^2].
KP_KINEMATIC = 10.0
KI_KINEMATIC = 2.0
KP_ACCEL = 1.0
KI_ACCEL = 0.05
#: Time constant [s] of the base velocity fusion: a first-order complementary filter that
#: follows the integrated accelerometer above ~1 / (2 pi tau) = 3 Hz and the leg
#: kinematics below it; its weight per tick is ``exp(-dt / tau)`` (0.980 at 1 ms, 0.990
#: at 0.5 ms). The kinematic velocity carries the joint-velocity noise times the leg's
#: lever (~0.02 rad/s x 0.6 m, ~1 cm/s a sample), the integrated accelerometer the
#: accelerometer's noise and, over tau, the tilt error's share of gravity
#: (1 mrad x 9.8 m/s^2 x 50 ms, 0.5 mm/s): 50 ms filters the first down to a few mm/s
#: and keeps the drift of the second far below it. Measured on the section-4 walk
#: replayed offline at the default sensing (seeds 0-2), tau = 10, 20, 50, 100, 200 ms give
#: a DCM estimate 1.9-2.1, 1.8-2.0, 1.7-2.0, 1.7-1.9, 1.7-1.9 mm RMS off the truth: past
#: 50 ms little is gained, and a longer tau trusts the accelerometer's integral longer.
VELOCITY_FUSION_TAU = 0.05


def debounce_ticks(duration: float, dt: float) -> int:
    """A debounce ``duration`` [s] in whole ticks of ``dt`` [s] (at least one)."""
    return max(1, int(round(duration / dt)))


def fusion_weight(tau: float, dt: float) -> float:
    """The velocity fusion's weight of the inertial prediction per tick of ``dt`` [s]."""
    return math.exp(-dt / tau)


def level_rotation(rotation: np.ndarray) -> np.ndarray:
    """The yaw-only rotation with ``rotation``'s heading."""
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))
