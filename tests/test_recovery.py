"""A push is recovered only when the DCM is back and the feet held meanwhile ([recovery])."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from biped_dcm.errors import ScenarioError
from biped_dcm.results import _recovery
from biped_dcm.scenario import EXPECT_THRESHOLDS, RecoverySpec, parse_scenario

DT = 0.001
DEFAULTS = RecoverySpec()
# Push on ticks [100, 200); the DCM error is 50 mm until tick 300, then 5 mm.
ERR = np.where(np.arange(1000) < 300, 0.05, 0.005)

ROBOT = """
name = "r"
backend = "{backend}"
[model]
com_height = 0.57
[plan]
footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0]]
"""


def _series(**spikes) -> dict[str, np.ndarray]:
    """Quiet feet (1 mm slip, 0.01 rad tilt, no swing contact) with ``name=(tick, value)``
    (``swing_impulse`` is a swing's impulse so far, as the robot's judge reports it)."""
    s = {
        "stance_slip": np.full(1000, 0.001),
        "foot_tilt": np.full(1000, 0.01),
        "swing_impulse": np.zeros(1000),
    }
    for name, (ticks, value) in spikes.items():
        s[name][ticks] = value
    return s


def test_recovered_on_the_first_tick_back_within_the_dcm_tolerance():
    """Quiet feet: recovered on tick 300, where the error first drops under 10 mm."""
    assert _recovery(ERR, _series(), DEFAULTS, DT, 100, 200, 1000) == (300, None)
    assert _recovery(ERR, {}, DEFAULTS, DT, 100, 200, 1000) == (300, None)  # the point mass


@pytest.mark.parametrize(
    ("name", "ticks", "value", "key"),
    [
        ("stance_slip", 250, 0.012, "sole_slip"),
        ("foot_tilt", 150, 0.12, "sole_tilt"),
        ("swing_impulse", slice(200, 205), 1.25, "swing_impulse"),
        ("stance_slip", slice(350, 600), 0.035, "sole_slip"),  # just after the DCM is back
    ],
)
def test_a_foot_that_did_not_hold_means_not_recovered(name, ticks, value, key):
    """A slide over 10 mm, a tilt over 0.1 rad or a swing taking over 1 N s, from the
    push's start on (also after the DCM is back, as at the margins where the catching sole
    slides once the DCM has returned): not recovered, and the reason names the key."""
    at, why = _recovery(ERR, _series(**{name: (ticks, value)}), DEFAULTS, DT, 100, 200, 1000)
    assert at is None and f"recovery.{key}" in why, why


def test_what_happens_before_the_push_or_from_the_next_one_on_does_not_count():
    """A slide before the push's start, a tilt from the next push's start (tick 800) on,
    and a swing taking 0.9 N s (under 1 N s) leave the push recovered."""
    series = _series(stance_slip=(50, 0.02), foot_tilt=(800, 0.3), swing_impulse=(250, 0.9))
    assert _recovery(ERR, series, DEFAULTS, DT, 100, 200, 800) == (300, None)


def test_never_back_is_not_recovered_and_says_so():
    """The DCM never back under the tolerance: not recovered, the reason says so."""
    at, why = _recovery(np.full(1000, 0.05), _series(), DEFAULTS, DT, 100, 200, 1000)
    assert at is None and "recovery.dcm_error" in why


def test_the_thresholds_are_scenario_keys():
    """[recovery] sets each threshold; a looser sole_slip turns a 12 mm slide recovered."""
    text = ROBOT.format(backend="mujoco") + (
        "[recovery]\ndcm_error = 0.02\nsole_slip = 0.015\nsole_tilt = 0.2\nswing_impulse = 2.0\n"
    )
    spec = parse_scenario(tomllib.loads(text), "<r>").recovery
    assert spec == RecoverySpec(0.02, 0.015, 0.2, 2.0)
    series = _series(stance_slip=(250, 0.012))
    assert _recovery(ERR, series, spec, DT, 100, 200, 1000) == (300, None)
    assert parse_scenario(tomllib.loads(ROBOT.format(backend="lip")), "<r>").recovery == DEFAULTS


def test_the_results_carry_the_settings_that_judged_the_pushes():
    """The results JSON's ``recovery``: the resolved settings (only ``dcm_error`` on the
    point mass, which has no feet; the robot's five: tests/test_recording.py)."""
    from biped_dcm.loop import n_ticks_for, run_scenario
    from biped_dcm.recording.null import NullRecorder
    from biped_dcm.results import summarize

    text = ROBOT.format(backend="lip") + "[recovery]\ndcm_error = 0.02\n"
    sc = parse_scenario(tomllib.loads(text), "<r>")
    result = summarize(run_scenario(sc, NullRecorder(n_ticks_for(sc), sc.sim.dt)))
    assert result["recovery"] == {"dcm_error": 0.02}


@pytest.mark.parametrize("key", ["sole_slip", "sole_tilt", "swing_impulse"])
def test_foot_thresholds_on_the_point_mass_are_refused(key):
    """The point mass has no feet: a foot threshold on backend = "lip" is an error."""
    text = ROBOT.format(backend="lip") + f"[recovery]\n{key} = 0.5\n"
    with pytest.raises(ScenarioError, match=f"recovery.{key}"):
        parse_scenario(tomllib.loads(text), "<r>")


def test_the_physical_metrics_are_expect_keys():
    """The four physical metrics can be bounded in [expect]."""
    keys = ("stance_slip_max", "foot_tilt_max", "swing_contact_impulse", "torque_limit_ratio_max")
    text = ROBOT.format(backend="mujoco") + "[expect]\n" + "".join(f"{k} = 1.5\n" for k in keys)
    sc = parse_scenario(tomllib.loads(text), "<r>")
    assert all(k in EXPECT_THRESHOLDS for k in keys)
    assert sc.expect.thresholds == {k: 1.5 for k in keys}
