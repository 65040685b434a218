"""ZMP controllers: open loop, end-of-step invariant (eq. 15), DCM tracking (eq. 17).

Pure numpy. Equation numbers refer to Dong et al. 2019 (docs/design.md#the-controllers). Every
controller maps (time, measured DCM, plan) to a ZMP command ``(2,)`` [m]; what the
feet can realise is not their business: clamping to the support polygon is done by
:mod:`biped_dcm.support`, called by the control loop, which also reports saturation.

All three hinge on the DCM dynamics xi' = w (xi - p), eq. (11). Holding the ZMP at p
for a time h moves the DCM to p + e^(wh) (xi - p); solving that for p gives the
one-shot "reach this DCM in h" command (xi_target - b xi) / (1 - b), b = e^(wh), which
is eq. (15) with h = time to the end of the step and eq. (17) with h = dT.
"""

from __future__ import annotations

import inspect
import math
from typing import Protocol, runtime_checkable

import numpy as np

from biped_dcm.checks import finite_scalar as _finite
from biped_dcm.errors import ControllerError
from biped_dcm.planner import DcmPlan

CONTROLLER_KINDS = ("open_loop", "end_of_step", "tracking")
"""The ``kind`` of every controller :func:`make_controller` can build."""
#: The tracking controller's default b = e^(w dT) (the paper's 1.1).
DEFAULT_B = 1.1
#: The end-of-step controller's default shortest horizon [s].
DEFAULT_MIN_HORIZON = 0.02


@runtime_checkable
class ZmpController(Protocol):
    """What the control loop needs from a ZMP controller.

    Attributes:
        kind: one of :data:`CONTROLLER_KINDS`.
    """

    kind: str

    def zmp(self, t: float, dcm_measured: np.ndarray, plan: DcmPlan) -> np.ndarray:
        """ZMP command ``(2,)`` [m] at time ``t`` [s] from the measured DCM ``(2,)`` [m]."""
        ...

    def params(self, omega: float | None = None) -> dict:
        """Resolved parameters, JSON-serialisable, including ``"kind"``.

        Args:
            omega: LIP natural frequency [1/s]; when given, parameters derived from it
                are included too.
        """
        ...


class OpenLoop:
    """The baseline: the planned ZMP, no feedback (docs/design.md#the-controllers)."""

    kind = "open_loop"

    def zmp(self, t: float, dcm_measured: np.ndarray, plan: DcmPlan) -> np.ndarray:
        """The planned ZMP ``plan.zmp(t)`` ``(2,)`` [m]; ``dcm_measured`` is ignored."""
        return plan.zmp(t)

    def params(self, omega: float | None = None) -> dict:
        """``{"kind": "open_loop"}``."""
        return {"kind": self.kind}

    def __repr__(self) -> str:
        return "OpenLoop()"


class EndOfStep:
    """One-step end-of-step invariant controller, eq. (15), generalised to ZMP ramps.

    Command, with xi_m the measured DCM, p_ref/xi_ref the plan's ZMP/DCM at t and
    h = max(time to the end of the step, min_horizon):

        p = p_ref(t) + b/(b-1) (xi_m - xi_ref(t)),   b = e^(w h)

    Why this is eq. (15). The DCM error e = xi_m - xi_ref obeys e' = w (e - (p - p_ref)).
    Holding the offset p - p_ref = d for the remaining time h gives
    e(h) = d + e^(wh) (e - d), which is zero for d = b/(b-1) e: the offset above brings
    the DCM onto the plan, i.e. onto xi_{k+1}, exactly at the end of the step, whatever
    the reference ZMP does meanwhile (also during a double-support ramp). When the
    reference ZMP is a constant p_k for the rest of the step, the plan gives
    xi_{k+1} = p_k + b (xi_ref - p_k), and then

        (xi_{k+1} - b xi_m)/(1 - b) = (p_k (1 - b) + b (xi_ref - xi_m))/(1 - b)
                                    = p_k + b/(b-1) (xi_m - xi_ref),

    which is eq. (15) exactly.

    Staying finite at the end of a step. As t -> (k+1) T, b -> 1 and the gain
    b/(b-1) ~ 1/(w h) grows without bound, amplifying measurement noise without limit.
    So the gain is only evaluated while the remaining time is at least ``min_horizon``;
    within the last ``min_horizon`` of a step the controller *holds* the ZMP offset
    p - p_ref it computed last (at a remaining time h >= min_horizon). That is still
    deadbeat: eq. (15) computed at h assumes exactly this offset held for the whole of
    h, so on the LIP the DCM reaches xi_{k+1} exactly at the end of the step, while the
    largest gain ever used is b_min/(b_min-1), b_min = e^(w min_horizon). The default
    0.02 s gives b_min = e^(4.427 * 0.02) = 1.093 for the paper's w (gain 11.8, the
    order of the tracking controller's b = 1.1, gain 11). The price: a disturbance that
    arrives within the last ``min_horizon`` is only corrected by the next step. If the
    controller has no offset of this step yet (its first call falls in the last
    ``min_horizon``), it uses the floored horizon h = min_horizon instead: a
    proportional DCM feedback of rate w/(b_min - 1).

    After ``t_end`` the target is ``dcm_end`` (time to step end is 0, so h =
    ``min_horizon``): p = dcm_end + b_min/(b_min-1) (xi_m - dcm_end).

    Args:
        min_horizon: floor of the horizon h [s], > 0.

    Raises:
        ControllerError: if ``min_horizon`` is not a positive finite number.
    """

    kind = "end_of_step"

    def __init__(self, min_horizon: float = DEFAULT_MIN_HORIZON) -> None:
        h = _finite(min_horizon, "min_horizon", ControllerError)
        if h <= 0.0:
            msg = f"end_of_step: min_horizon must be > 0 [s], got {h}"
            raise ControllerError(msg, "min_horizon")
        self.min_horizon = h
        self._held_step = -1
        self._held_offset = np.zeros(2)

    def horizon(self, t: float, plan: DcmPlan) -> float:
        """The horizon h = max(time to step end, min_horizon) [s] used at ``t``."""
        return max(plan.time_to_step_end(t), self.min_horizon)

    def zmp(self, t: float, dcm_measured: np.ndarray, plan: DcmPlan) -> np.ndarray:
        """ZMP command ``(2,)`` [m] (see the class docstring)."""
        remaining = plan.time_to_step_end(t)
        step = plan.step_index(t) if t < plan.t_end else -2
        if remaining < self.min_horizon and step == self._held_step:
            return plan.zmp(t) + self._held_offset
        b = math.exp(plan.omega * max(remaining, self.min_horizon))
        offset = b / (b - 1.0) * (np.asarray(dcm_measured, dtype=float) - plan.dcm(t))
        if remaining >= self.min_horizon:
            self._held_step, self._held_offset = step, offset
        return plan.zmp(t) + offset

    def params(self, omega: float | None = None) -> dict:
        """``kind`` and ``min_horizon`` [s]; with ``omega``, also ``b_min`` = e^(w min_horizon)."""
        out: dict = {"kind": self.kind, "min_horizon": self.min_horizon}
        if omega is not None:
            out["b_min"] = math.exp(float(omega) * self.min_horizon)
        return out

    def __repr__(self) -> str:
        return f"EndOfStep(min_horizon={self.min_horizon!r})"


class Tracking:
    """Real-time DCM tracking controller, eq. (17), taken literally.

        p = (xi_ref(t + dT) - b xi_m) / (1 - b),   b = e^(w dT),  dT = ln(b) / w

    In closed loop xi' = w (xi - p) = -w/(b-1) (xi - xi_ref(t + dT)): the DCM follows the
    reference dT ahead through a first-order lag of rate w/(b-1) (44.3 1/s, a 23 ms time
    constant, for the paper's b = 1.1, w = 4.427). Where t and t + dT lie in the same
    constant-ZMP segment, xi_ref(t + dT) = p + b (xi_ref(t) - p), so a zero DCM error
    gives exactly the planned ZMP. After the plan ends, xi_ref(t + dT) = dcm_end.

    Within dT before a ZMP switch the lookahead already sees the next segment, so even a
    DCM exactly on the plan gets a command off the planned ZMP. On the paper's gait
    (instantaneous exchange, b = 1.1) that is up to 0.18 m of ZMP offset in the last
    21.5 ms of each step and a 1 cm DCM departure from the plan at the step boundary,
    which the loop then removes; a 0.2 s double-support ramp cuts it to 12 mm / 1.5 mm.

    Args:
        b: e^(w dT), > 1 (the paper: 1.1; the paper's b = e^(dT) is dimensionally
            wrong, docs/design.md#the-controllers).

    Raises:
        ControllerError: if ``b`` is not a finite number > 1.
    """

    kind = "tracking"

    def __init__(self, b: float = DEFAULT_B) -> None:
        bb = _finite(b, "b", ControllerError)
        if bb <= 1.0:
            raise ControllerError(f"tracking: b = e^(w dT) must be > 1, got {bb}", "b")
        self.b = bb
        self._log_b = math.log(bb)

    def lookahead(self, omega: float) -> float:
        """The horizon dT = ln(b) / w [s] for the LIP frequency ``omega`` [1/s]."""
        return self._log_b / omega

    def zmp(self, t: float, dcm_measured: np.ndarray, plan: DcmPlan) -> np.ndarray:
        """ZMP command ``(2,)`` [m], eq. (17)."""
        b = self.b
        rx, ry = plan.dcm(t + self._log_b / plan.omega).tolist()
        mx, my = float(dcm_measured[0]), float(dcm_measured[1])  # floats: a 1 kHz call
        return np.array(((rx - b * mx) / (1.0 - b), (ry - b * my) / (1.0 - b)))

    def params(self, omega: float | None = None) -> dict:
        """``kind`` and ``b``; with ``omega``, also ``dT`` [s] and the lag ``rate`` [1/s]."""
        out: dict = {"kind": self.kind, "b": self.b}
        if omega is not None:
            out["dT"] = self.lookahead(float(omega))
            out["rate"] = float(omega) / (self.b - 1.0)
        return out

    def __repr__(self) -> str:
        return f"Tracking(b={self.b!r})"


_CLASSES: dict[str, type] = {"open_loop": OpenLoop, "end_of_step": EndOfStep, "tracking": Tracking}


def make_controller(kind: str, **params: float) -> ZmpController:
    """Build a controller by kind.

    Args:
        kind: one of :data:`CONTROLLER_KINDS`.
        **params: the controller's constructor arguments (``min_horizon`` for
            ``end_of_step``, ``b`` for ``tracking``, none for ``open_loop``).

    Returns:
        The controller.

    Raises:
        ControllerError: unknown kind (the message names it and the allowed ones), unknown
            parameter names, or invalid values (``b <= 1``, ``min_horizon <= 0``).
    """
    cls = _CLASSES.get(kind)
    if cls is None:
        allowed = ", ".join(repr(k) for k in CONTROLLER_KINDS)
        raise ControllerError(f"unknown controller kind {kind!r}; allowed: {allowed}", "kind")
    accepted = list(inspect.signature(cls).parameters)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ControllerError(
            f"controller {kind!r} does not take {', '.join(unknown)}; "
            f"it takes: {', '.join(accepted) if accepted else 'no parameters'}",
            unknown[0],
        )
    return cls(**params)
