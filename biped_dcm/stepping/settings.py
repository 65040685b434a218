"""The ``[stepping]`` table of a scenario: limits of the step adjustment and its weights.

Parsed by :func:`parse_stepping` from the scenario reader. Every key is documented in
``scenarios/README.md``; the defaults are the robot's, derived from its leg geometry in
docs/stepping.md.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from biped_dcm.errors import ScenarioError
from biped_dcm.scenario_reader import show

#: The longest distance between consecutive footprints the robot's legs span [m] (the
#: plan's own bound, scenario.ROBOT_MAX_STEP; kept here so the module stands alone,
#: a test holds the two equal).
LEG_SPAN = 0.6


@dataclass(frozen=True)
class SteppingSpec:
    """Step adjustment settings (docs/stepping.md).

    The step limits are in the world frame (the plans walk along +x) and relative to
    the stance footprint: the next footprint lies within ``step_length_forward`` ahead
    and ``step_length_backward`` behind it, and ``width_min`` to ``width_max`` to the
    side the swing foot is on (never under or across the stance foot).

    Attributes:
        enabled: adapt the steps (default off: the footprints and times are the plan's).
        step_length_forward: [m], > 0.
        step_length_backward: [m], >= 0.
        width_min: [m], > 0. width_max: [m], >= width_min.
        swing_time_min: shortest swing, lift-off to touch-down [s].
        swing_speed_max: largest mean horizontal speed of the swing sole, per axis,
            over the rest of its horizontal motion as the re-aimed swing flies it
            (done at 85 % of the re-timed swing, no sooner than halfway through the
            time left) [m/s].
        reach_ahead: furthest the next footprint may land ahead of the COM at the
            touch-down, along the walking direction [m] (the swing leg's reach; the COM
            predicted on the LIP with the CoP held, as the DCM; needs the measured COM).
        freeze: no change in the last ``freeze`` of a swing [s] (the sole comes down
            vertically in the last 15 % of a swing: 0.12 s of the nominal 0.8 s).
        period: the adapter runs every ``period`` [s] (a whole number of ticks).
        ankle_share: fraction of the sole's half-size (less the ZMP margin) the adapter
            leaves to the ankle: while the end-of-step ZMP offset that brings the DCM
            onto the plan fits in it, nothing moves.
        weight_step: cost of moving the footprint from its nominal place [1/m^2].
        weight_time: cost of changing tau = e^(w T_left) from its nominal value [1].
        weight_offset: cost of a DCM offset at touch-down other than the plan's [1/m^2].
        horizon: steps the adapter decides: 1 (the next footprint and the time left) or
            2 (also the footprint after next, against the DCM offset at the end of the
            next step); 1 where the plan has no second step.
        weight_step_next: cost of moving the footprint after next [1/m^2] (horizon 2).
        weight_offset_next: cost of a DCM offset at the end of the next step other than
            the plan's [1/m^2] (horizon 2).
        double_support_min: a shorter double support [s] the adapter may give the
            step after a touch-down it decides (the weight moves onto the adapted
            footprint that much sooner), where that decision costs less than with the
            plan's (default 0.05 s: measured best on both backends, docs/stepping.md); one
            as long as the plan's double support or longer: always the plan's.
    """

    enabled: bool = False
    step_length_forward: float = 0.5
    step_length_backward: float = 0.25
    width_min: float = 0.15
    width_max: float = 0.38
    swing_time_min: float = 0.2
    swing_speed_max: float = 2.4
    reach_ahead: float = 0.28
    freeze: float = 0.12
    period: float = 0.01
    ankle_share: float = 0.6
    weight_step: float = 1.0
    weight_time: float = 0.01
    weight_offset: float = 10.0
    horizon: int = 2
    weight_step_next: float = 1.0
    weight_offset_next: float = 10.0
    double_support_min: float = 0.05

    def period_ticks(self, dt: float) -> int:
        """``period`` in whole ticks of ``dt`` [s]."""
        return max(int(round(self.period / dt)), 1)


#: Numeric keys: (low, high, strict_low, unit).
_BOUNDS = {
    "step_length_forward": (0.0, LEG_SPAN, True, "m"),
    "step_length_backward": (0.0, LEG_SPAN, False, "m"),
    "width_min": (0.0, LEG_SPAN, True, "m"),
    "width_max": (0.0, LEG_SPAN, True, "m"),
    "swing_time_min": (0.0, 10.0, True, "s"),
    "swing_speed_max": (0.01, 100.0, False, "m/s"),
    "reach_ahead": (0.0, LEG_SPAN, True, "m"),
    "freeze": (0.0, 10.0, False, "s"),
    "period": (0.0, 1.0, True, "s"),
    "ankle_share": (0.0, 1.0, False, ""),
    "weight_step": (1e-6, 1e6, False, "1/m^2"),
    "weight_time": (1e-6, 1e6, False, ""),
    "weight_offset": (1e-6, 1e6, False, "1/m^2"),
    "weight_step_next": (1e-6, 1e6, False, "1/m^2"),
    "weight_offset_next": (1e-6, 1e6, False, "1/m^2"),
}

#: The horizons the adapter knows (steps decided ahead).
HORIZONS = (1, 2)


def parse_stepping(reader, dt: float) -> SteppingSpec:
    """The ``[stepping]`` table from a scenario's ``_Reader`` of it.

    Args:
        reader: the scenario reader of the table (``top.sub("stepping")``).
        dt: the tick [s] (the period must be a whole number of ticks).

    Raises:
        ScenarioError: a wrong type or value or an unknown key; the message names the
            file, the key and the value.
    """
    d = SteppingSpec()
    enabled = reader.boolean("enabled", d.enabled)
    values = {}
    for name, (low, high, strict, unit) in _BOUNDS.items():
        values[name] = reader.number(
            name, getattr(d, name), low=low, strict_low=strict, high=high, unit=unit
        )
    horizon = reader.raw("horizon", d.horizon)
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon not in HORIZONS:
        raise reader.fail(
            "horizon", f"must be the integer 1 or 2 (steps decided ahead; got {show(horizon)})"
        )
    values["double_support_min"] = reader.number(
        "double_support_min", d.double_support_min, low=0.0, high=10.0, unit="s"
    )
    reader.done()
    if values["width_max"] < values["width_min"]:
        key = "width_max" if "width_max" in reader.given else "width_min"
        raise ScenarioError(
            reader.path,
            f"stepping.{key}",
            f"width_max must be >= width_min (got width_min = {values['width_min']:g} m, "
            f"width_max = {values['width_max']:g} m)",
        )
    ticks = values["period"] / dt
    if abs(ticks - round(ticks)) > 1e-6 or round(ticks) < 1:
        raise ScenarioError(
            reader.path,
            "stepping.period",
            f"must be a whole number (>= 1) of ticks of sim.dt = {dt:g} s "
            f"(got {values['period']:g})",
        )
    return SteppingSpec(enabled=enabled, horizon=horizon, **values)


def stepping_resolved(spec: SteppingSpec) -> dict:
    """The settings as a plain dictionary (the results JSON's ``stepping`` object)."""
    return asdict(spec)
