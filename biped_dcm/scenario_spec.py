"""What a scenario is: the frozen dataclasses a validated scenario file becomes
(:func:`biped_dcm.scenario.load_scenario` reads and checks the file)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from biped_dcm.controllers import CONTROLLER_KINDS
from biped_dcm.errors import ScenarioError
from biped_dcm.sensing.settings import SensingSpec
from biped_dcm.stepping.settings import SteppingSpec

BACKENDS = ("lip", "mujoco")
OUTCOMES = ("recover", "fall")

#: Expectation thresholds: key -> (metric it bounds, meaning). All are upper bounds
#: except those ending in ``_min``.
EXPECT_THRESHOLDS = {
    "dcm_error_final": "measured-minus-planned DCM distance at the end of the run [m], at most",
    "dcm_error_max": "largest measured-minus-planned DCM distance [m], at most",
    "dcm_end_error_max": "largest |measured - planned| end-of-step DCM over all steps [m], at most",
    "dcm_error_growth_min": "final DCM error / DCM error when the last push ended, at least",
    "zmp_cop_rms": "RMS of commanded ZMP minus measured CoP in single support [m], at most",
    "dcm_error_rms": "RMS of measured-minus-planned DCM distance [m], at most",
    "touchdown_error_max": "largest touch-down distance from its footprint [m], at most",
    "ik_residual_max": "largest IK residual [m], at most",
    "recovery_time_max": "longest time from a push's end until it is recovered (see [recovery]) "
    "[s], at most (a push never recovered fails it)",
    "com_error_final": "final horizontal COM distance from the planned final COM [m], at most",
    "stance_slip_max": "largest horizontal slide of a loaded stance sole since it landed [m], "
    "at most",
    "foot_tilt_max": "largest tilt of a loaded sole from level [rad], at most",
    "swing_contact_impulse": "largest ground impulse on a foot in one swing [N s], at most",
    "torque_limit_ratio_max": "largest |joint torque asked| / motor limit, at most",
    "estimate_dcm_error_rms": "RMS of the estimated minus the true DCM [m], at most",
    "step_adjustment_max": "largest distance of a footprint from where the plan had it [m], "
    "at most",
}


@dataclass(frozen=True)
class ModelSpec:
    """The point-mass model: ``omega`` [1/s], ``com_height`` [m], ``mass`` [kg], sole size [m]."""

    omega: float
    com_height: float
    mass: float
    sole_length: float
    sole_width: float


@dataclass(frozen=True)
class PlanSpec:
    """Footprints ``(n, 2)`` [m] and timing [s] of the DCM plan."""

    footsteps: tuple[tuple[float, float], ...]
    step_time: float
    double_support: float
    dcm_end: tuple[float, float] | None
    initial_com: tuple[float, float] | None


@dataclass(frozen=True)
class ControllerSpec:
    """Which ZMP controller and its parameters; ``zmp_margin`` [m] inside the support polygon."""

    kind: str
    b: float
    min_horizon: float
    clamp_zmp: bool
    zmp_margin: float


@dataclass(frozen=True)
class PushSpec:
    """A horizontal push: ``force`` ``(fx, fy)`` [N] from ``start`` for ``duration`` [s].

    ``body`` (MuJoCo backend) names the body it acts on; ``None`` means the
    whole-body COM, the point-mass equivalent of eq. (16). ``point`` [m] is the
    application point in that body's frame.
    """

    start: float
    duration: float
    force: tuple[float, float]
    body: str | None = None
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def impulse(self) -> tuple[float, float]:
        """Impulse ``(2,)`` [N s] the push delivers."""
        return (self.force[0] * self.duration, self.force[1] * self.duration)


@dataclass(frozen=True)
class SimSpec:
    """Simulation settings: tick ``dt`` [s], run past the plan by ``settle`` [s]."""

    dt: float
    settle: float
    fall_dcm_error: float


@dataclass(frozen=True)
class RobotSpec:
    """Settings of the full robot (``backend = "mujoco"``).

    Attributes:
        stance_width: lateral distance of the feet when side by side [m].
        swing_clearance: swing-sole apex above the higher end [m].
        weight_shift: duration of the initial weight shift onto footprint 0 [s].
        kp: joint-space stiffness of the whole-body QP's posture task [1/s^2].
        kd: its damping [1/s].
        multibody_offset: subtract the CoP shift of the motion's angular momentum.
        joint_level: how the joint setpoint reaches the motors: ``"torque"`` (the
            whole-body QP, torques to motors) or ``"position"`` (the MJCF's position
            servos track the setpoint, a stabiliser realises the ZMP).
        cmp_strategy: where the controller wants a ZMP outside the support polygon, ask
            the whole-body QP for the angular momentum rate that puts the CMP there
            (torque joint level only; :mod:`biped_dcm.robot.wbc`). ``None`` (not given):
            on with step adjustment, off without (:func:`robot_settings`).
        contact_weight: weight of the whole-body QP's task that holds the stance soles
            still (torque joint level only; ``WbcGains.contact_weight``). ``None`` (not
            given): :data:`CONTACT_WEIGHT_STEPPING` with step adjustment, else
            :data:`CONTACT_WEIGHT` (:func:`robot_settings`).
    """

    stance_width: float = 0.3
    swing_clearance: float = 0.05
    weight_shift: float = 1.0
    kp: float = 400.0
    kd: float = 40.0
    multibody_offset: bool = True
    joint_level: str = "torque"
    cmp_strategy: bool | None = None
    contact_weight: float | None = None


#: The whole-body QP's stance-sole task weight without step adjustment, and with it.
CONTACT_WEIGHT = 1000.0
CONTACT_WEIGHT_STEPPING = 1.0e4


def robot_settings(robot: RobotSpec, stepping_enabled: bool) -> RobotSpec:
    """``robot`` with the keys left to their defaults resolved: with step adjustment on at
    the torque joint level, the CMP strategy on and the contact task at
    :data:`CONTACT_WEIGHT_STEPPING` (measured best for recovering by a step: docs/stepping.md);
    otherwise off and :data:`CONTACT_WEIGHT`. A key the scenario gives is kept."""
    stepping = stepping_enabled and robot.joint_level == "torque"
    cmp_strategy = stepping if robot.cmp_strategy is None else robot.cmp_strategy
    weight = robot.contact_weight
    if weight is None:
        weight = CONTACT_WEIGHT_STEPPING if stepping else CONTACT_WEIGHT
    return replace(robot, cmp_strategy=cmp_strategy, contact_weight=weight)


#: The robot's joint levels (``[robot] joint_level``).
JOINT_LEVELS = ("torque", "position")


@dataclass(frozen=True)
class RecoverySpec:
    """When a push counts as recovered (``recovered_at``).

    The DCM must be back within ``dcm_error`` [m] of the plan after the push's end, and
    from the push's start until the next push (or the run's end) no loaded stance sole
    may slide more than ``sole_slip`` [m] or tilt more than ``sole_tilt`` [rad], nor a
    swinging foot take more than ``swing_impulse`` [N s] from the ground in one swing,
    nor the two soles overlap more than ``sole_overlap`` [m] (the model does not collide
    them: a swing sole passing through the stance sole is no physical step).
    The point mass has no feet: on ``backend = "lip"`` only ``dcm_error`` applies.
    """

    dcm_error: float = 0.01
    sole_slip: float = 0.01
    sole_tilt: float = 0.1
    swing_impulse: float = 1.0
    sole_overlap: float = 0.0


@dataclass(frozen=True)
class ExpectSpec:
    """What the run must show: ``outcome`` and optional metric thresholds."""

    outcome: str
    thresholds: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """A whole validated scenario."""

    path: str
    name: str
    description: str
    backend: str
    model: ModelSpec
    plan: PlanSpec
    controller: ControllerSpec
    pushes: tuple[PushSpec, ...]
    sim: SimSpec
    expect: ExpectSpec
    robot: RobotSpec = field(default_factory=RobotSpec)
    source: str = ""
    recovery: RecoverySpec = field(default_factory=RecoverySpec)
    sensing: SensingSpec = field(default_factory=SensingSpec)
    stepping: SteppingSpec = field(default_factory=SteppingSpec)
    #: ``TABLE.KEY=VALUE`` settings applied over the file (``--set``), in order.
    overrides: tuple[str, ...] = ()

    def with_controller(self, kind: str) -> Scenario:
        """The same scenario under another controller kind (``--controller``)."""
        if kind not in CONTROLLER_KINDS:
            raise ScenarioError(
                self.path,
                "controller.kind",
                f"unknown controller {kind!r}; allowed: " + ", ".join(CONTROLLER_KINDS),
            )
        c = self.controller
        new = ControllerSpec(kind, c.b, c.min_horizon, c.clamp_zmp, c.zmp_margin)
        return Scenario(**{**self.__dict__, "controller": new})

    @property
    def robot_resolved(self) -> RobotSpec:
        """The ``[robot]`` settings the run uses (:func:`robot_settings`: the defaults that
        follow ``[stepping] enabled`` filled in)."""
        return robot_settings(self.robot, self.stepping.enabled)

    def resolved(self) -> dict[str, Any]:
        """Every setting with defaults filled in, JSON-serialisable."""
        d = asdict(self)
        d.pop("source")
        d["robot"] = asdict(self.robot_resolved)
        d["expect"] = {"outcome": self.expect.outcome, **self.expect.thresholds}
        return d
