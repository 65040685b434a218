"""The tables of a scenario file, one reader each: ``[model]``, ``[plan]``,
``[controller]``, ``[sim]``, ``[[push]]``, ``[robot]``, ``[recovery]``, ``[expect]``
(``[sensing]`` and ``[stepping]`` live with what they configure), and the bounds every
value is checked against. :func:`biped_dcm.scenario.parse_scenario` calls them in this
order; each raises :class:`~biped_dcm.errors.ScenarioError` naming the file, the key and
what is allowed.
"""

from __future__ import annotations

import math
import re

from biped_dcm.controllers import CONTROLLER_KINDS, DEFAULT_B, DEFAULT_MIN_HORIZON
from biped_dcm.errors import ScenarioError
from biped_dcm.lip import GRAVITY, com_height_from_omega, omega_from_com_height
from biped_dcm.scenario_reader import _Reader, show
from biped_dcm.scenario_spec import (
    EXPECT_THRESHOLDS,
    JOINT_LEVELS,
    OUTCOMES,
    ControllerSpec,
    ExpectSpec,
    ModelSpec,
    PlanSpec,
    PushSpec,
    RecoverySpec,
    RobotSpec,
    SimSpec,
)

#: Bounds on the run's size: they keep every run's time and memory finite.
MAX_FILE_BYTES = 1_000_000
MAX_TICKS = 300_000  # ticks of the loop (5 min at 1 kHz)
MAX_FOOTSTEPS = 1000
MAX_PUSHES = 100
MAX_NAME = 100  # characters of `name` (it names the output files)
MAX_COORD = 1000.0  # [m] footprints, dcm_end, initial_com
#: COM height [m] the point mass may have; on the robot, what its legs reach while
#: standing on the initial footprints (the weight shift's IK, measured).
COM_HEIGHT = {"lip": (0.01, 100.0), "mujoco": (0.48, 0.62)}
#: Longest distance between consecutive footprints the robot's legs span [m].
ROBOT_MAX_STEP = 0.6
#: Shortest single support (step_time - double_support) the robot swings a leg in [s].
ROBOT_MIN_SWING = 0.2
#: Lateral distance of the robot's soles side by side [m]: no overlap (sole 0.12 m wide)
#: to what its hips reach (the set-up's IK, measured).
ROBOT_STANCE_WIDTH = (0.15, 0.38)
#: The ``[robot]`` gains of the whole-body QP, each with the task it weighs.
WHOLE_BODY_QP_GAINS = {"kp": "posture", "kd": "posture", "contact_weight": "contact"}
#: The ``[robot]`` keys only the torque joint level has: those gains and the CMP strategy.
WHOLE_BODY_QP_KEYS = (*WHOLE_BODY_QP_GAINS, "cmp_strategy")


def robot_max_stance_width(com_height: float) -> float:
    """Widest stance [m] the robot's legs reach at a COM height [m] with its weight on
    either foot (the weight shift's IK, measured on a grid: 0.30 m at 0.48 m, 0.32 m at
    0.50 m, 0.34 m at 0.52 m, 0.38 m at 0.57 to 0.62 m; kept a little inside it)."""
    return min(ROBOT_STANCE_WIDTH[1], 0.30 + (com_height - 0.48))


#: The robot's sole (the MJCF's sole box) [m]: the ZMP margin must leave room in it.
#: (The robot backend reads its own from the MJCF; a test holds the two equal.)
ROBOT_SOLE = (0.22, 0.12)
#: The robot's mass [kg] (mjcf/biped.xml).
ROBOT_MASS = 26.523
#: Characters allowed in an explicit ``name`` (it becomes a file name in ``--out``).
NAME_PATTERN = re.compile(r"[^\W_][\w.+-]*")


def read_model(top: _Reader, backend: str) -> tuple[ModelSpec, str]:
    """``[model]``, and the key its omega came from (``model.omega`` or
    ``model.com_height``)."""
    robot_backend = backend == "mujoco"
    m = top.sub("model")
    if m.has("omega") and m.has("com_height"):
        raise m.fail("omega", "give either omega or com_height, not both")
    gravity = GRAVITY
    z_low, z_high = COM_HEIGHT[backend]
    reach = " (what the robot's legs reach)" if robot_backend else ""
    if m.has("omega"):
        w_low = math.sqrt(gravity / z_high)
        w_high = math.sqrt(gravity / z_low)
        omega = m.check_number("omega", m.raw("omega"))
        if not w_low <= omega <= w_high:
            raise m.fail(
                "omega",
                f"must be in [{w_low:.4g}, {w_high:.4g}] 1/s, a COM height of {z_low:g} to "
                f"{z_high:g} m{reach} (got {omega:g})",
            )
        com_height = com_height_from_omega(omega, gravity)
    else:
        com_height = m.check_number(
            "com_height",
            m.raw("com_height", 0.5),
            low=0.0,
            strict_low=True,
        )
        if not z_low <= com_height <= z_high:
            raise m.fail(
                "com_height", f"must be in [{z_low:g}, {z_high:g}] m{reach} (got {com_height:g})"
            )
        omega = omega_from_com_height(com_height, gravity)
    model = ModelSpec(
        omega=omega,
        com_height=com_height,
        mass=m.number("mass", ROBOT_MASS, low=0.01, high=1e5, unit="kg"),
        sole_length=m.number("sole_length", ROBOT_SOLE[0], low=0.01, high=2.0, unit="m"),
        sole_width=m.number("sole_width", ROBOT_SOLE[1], low=0.01, high=2.0, unit="m"),
    )
    m.done()
    omega_key = "model.omega" if "omega" in m.given else "model.com_height"
    if backend == "mujoco":
        # The robot's own mass and soles are those of mjcf/biped.xml; a different value
        # here would be silently ignored, so it is refused.
        length, width = ROBOT_SOLE
        robot_values = {"mass": ROBOT_MASS, "sole_length": length, "sole_width": width}
        for key, value in robot_values.items():
            if abs(getattr(model, key) - value) > 1e-9:
                raise m.fail(
                    key,
                    f'backend = "mujoco" uses the robot\'s own value ({value:g}, from '
                    f'mjcf/biped.xml); {getattr(model, key):g} applies only to backend = "lip"',
                )
    return model, omega_key


def read_plan(top: _Reader, robot_backend: bool) -> PlanSpec:
    """``[plan]``: the footprints, their timing, the DCM's end and the initial COM."""
    p = top.sub("plan")
    raw_steps = p.raw("footsteps")
    if raw_steps is None:
        raise p.fail("footsteps", "required key is missing (a list of [x, y] in m)")
    if not isinstance(raw_steps, list):
        raise p.fail("footsteps", f"expected a list of [x, y] pairs (got {show(raw_steps)})")
    if not 2 <= len(raw_steps) <= MAX_FOOTSTEPS:
        raise p.fail(
            "footsteps",
            f"need at least two footprints and at most {MAX_FOOTSTEPS} (got {len(raw_steps)})",
        )
    footsteps = tuple(
        p.vector(f"footsteps[{i}]", 2, value=s, bound=MAX_COORD, unit="m")
        if isinstance(s, list)
        else _bad(p, f"footsteps[{i}]", f"expected [x, y] (got {show(s)})")
        for i, s in enumerate(raw_steps)
    )
    if robot_backend:
        for i in range(1, len(footsteps)):
            gap = math.dist(footsteps[i - 1], footsteps[i])
            if gap > ROBOT_MAX_STEP:
                raise p.fail(
                    f"footsteps[{i}]",
                    f"{gap:.3g} m from footprint {i - 1} {show(raw_steps[i - 1])}; the robot's "
                    f"legs span at most {ROBOT_MAX_STEP:g} m between consecutive footprints "
                    f"(got {show(raw_steps[i])})",
                )
    step_time = p.number("step_time", 1.0, low=0.01, high=10.0, unit="s")
    double_support = p.number("double_support", 0.0, low=0.0, unit="s")
    if double_support >= step_time:
        raise p.fail(
            "double_support", f"must be < step_time ({step_time:g} s) (got {double_support:g})"
        )
    if robot_backend and step_time - double_support < ROBOT_MIN_SWING:
        bad_key = "double_support" if "double_support" in p.given else "step_time"
        raise p.fail(
            bad_key,
            f"the robot needs a single support (step_time - double_support) of at least "
            f"{ROBOT_MIN_SWING:g} s to swing a leg (got {step_time - double_support:g} s)",
        )
    plan = PlanSpec(
        footsteps=footsteps,
        step_time=step_time,
        double_support=double_support,
        dcm_end=p.vector("dcm_end", 2, bound=MAX_COORD, unit="m"),
        initial_com=p.vector("initial_com", 2, bound=MAX_COORD, unit="m"),
    )
    p.done()
    return plan


def read_controller(top: _Reader, model: ModelSpec, robot_backend: bool) -> ControllerSpec:
    """``[controller]``."""
    c = top.sub("controller")
    sole = ROBOT_SOLE if robot_backend else (model.sole_length, model.sole_width)
    margin_max = 0.5 * min(sole)
    controller = ControllerSpec(
        kind=c.string("kind", "tracking", CONTROLLER_KINDS),
        b=c.number("b", DEFAULT_B, low=1.001, high=100.0),
        min_horizon=c.number("min_horizon", DEFAULT_MIN_HORIZON, low=0.001, high=10.0, unit="s"),
        clamp_zmp=c.boolean("clamp_zmp", robot_backend),
        zmp_margin=c.number(
            "zmp_margin",
            0.01,
            low=0.0,
            high=margin_max,
            strict_high=True,
            unit=f"m (half the {'robot' if robot_backend else 'model'}'s sole width)",
        ),
    )
    c.done()
    return controller


def read_sim(top: _Reader, backend: str, plan: PlanSpec, path: str) -> SimSpec:
    """``[sim]``, the run's length bounded by :data:`MAX_TICKS`."""
    footsteps, step_time = plan.footsteps, plan.step_time
    s = top.sub("sim")
    sim = SimSpec(
        dt=s.number("dt", 0.001, low=1e-4, high=0.01, unit="s"),
        settle=s.number("settle", 1.0, low=0.0, high=60.0, unit="s"),
        fall_dcm_error=s.number(
            "fall_dcm_error", 0.5, low=0.0, strict_low=True, high=100.0, unit="m"
        ),
    )
    s.done()
    if backend == "mujoco" and sim.fall_dcm_error != 0.5:
        raise s.fail(
            "fall_dcm_error",
            'applies only to backend = "lip"; the robot\'s falls are judged physically '
            "(pelvis height, trunk tilt, a knee or hip on the floor, a solver failure)",
        )
    run_time = len(footsteps) * step_time + sim.settle
    ticks = run_time / sim.dt
    if ticks > MAX_TICKS:
        given = [k for k in ("dt", "settle") if k in s.given]
        bad_key = f"sim.{given[0]}" if given else "plan.footsteps"
        raise ScenarioError(
            path,
            bad_key,
            f"the run would be {ticks:.4g} ticks ((footprints x step_time + settle) / dt = "
            f"{run_time:g} s / {sim.dt:g} s), at most {MAX_TICKS} allowed",
        )
    return sim


def read_pushes(top: _Reader, backend: str, run_time: float, path: str) -> tuple[PushSpec, ...]:
    """``[[push]]``: each within the run (``run_time`` [s])."""
    raw_pushes = top.raw("push", [])
    if not isinstance(raw_pushes, list):
        raise top.fail("push", f"expected an array of tables [[push]] (got {show(raw_pushes)})")
    if len(raw_pushes) > MAX_PUSHES:
        raise top.fail("push", f"at most {MAX_PUSHES} pushes (got {len(raw_pushes)})")
    pushes = []
    for i, raw in enumerate(raw_pushes):
        if not isinstance(raw, dict):
            raise top.fail(f"push[{i}]", f"expected a table [[push]] (got {show(raw)})")
        r = _Reader(path, raw, f"push[{i}].")
        body = r.raw("body", None)
        if body is not None:
            r.table["body"] = body
            body = r.string("body", max_len=MAX_NAME)
        if body is not None and backend == "lip":
            raise r.fail(
                "body", 'only backend = "mujoco" pushes a body; the point mass is pushed at its COM'
            )
        start = r.number(
            "start",
            low=0.0,
            high=run_time,
            strict_high=True,
            unit=f"s (the run ends at {run_time:g} s)",
        )
        force = r.vector("force", 2, bound=1e4, unit="N")
        if body is None and r.has("point"):
            raise r.fail(
                "point",
                "a point is given in the frame of a body: set push.body too "
                "(without one the push acts at the whole-body COM)",
            )
        pushes.append(
            PushSpec(
                start=start,
                duration=r.number("duration", low=0.0, strict_low=True, high=1000.0, unit="s"),
                force=force or _bad(r, "force", "required key is missing"),
                body=body,
                point=r.vector("point", 3, [0.0, 0.0, 0.0], bound=10.0, unit="m"),
            )
        )
        r.done()
    return tuple(pushes)


def read_robot(
    top: _Reader, backend: str, model: ModelSpec, omega_key: str, path: str
) -> RobotSpec:
    """``[robot]`` (the robot backend's only)."""
    robot_backend = backend == "mujoco"
    com_height = model.com_height
    r = top.sub("robot")
    defaults = RobotSpec()
    w_low, w_high = ROBOT_STANCE_WIDTH
    robot = RobotSpec(
        stance_width=r.number(
            "stance_width", defaults.stance_width, low=w_low, high=w_high, unit="m"
        ),
        swing_clearance=r.number(
            "swing_clearance", defaults.swing_clearance, low=0.0, high=0.3, unit="m"
        ),
        weight_shift=r.number("weight_shift", defaults.weight_shift, low=0.2, high=10.0, unit="s"),
        kp=r.number("kp", defaults.kp, low=0.0, strict_low=True, high=1e5),
        kd=r.number("kd", defaults.kd, low=0.0, high=1e4),
        multibody_offset=r.boolean("multibody_offset", defaults.multibody_offset),
        joint_level=r.string("joint_level", defaults.joint_level, allowed=JOINT_LEVELS),
        # Not given: None, the default that follows [stepping] (scenario_spec.robot_settings).
        cmp_strategy=r.boolean("cmp_strategy", False) if "cmp_strategy" in r.given else None,
        contact_weight=(
            r.number("contact_weight", low=1.0, high=1e6) if "contact_weight" in r.given else None
        ),
    )
    r.done()
    if robot.joint_level == "position":
        for key, task in WHOLE_BODY_QP_GAINS.items():
            if key in r.given:
                raise r.fail(
                    key,
                    f"is a gain of the whole-body QP's {task} task: it applies only to "
                    f'joint_level = "torque" (got {show(getattr(robot, key))} with '
                    'joint_level = "position")',
                )
        if robot.cmp_strategy:
            raise r.fail(
                "cmp_strategy",
                "asks the whole-body QP for angular momentum: it applies only to "
                'joint_level = "torque" (got true with joint_level = "position")',
            )
    if robot_backend and robot.stance_width > robot_max_stance_width(com_height) + 1e-12:
        key = "robot.stance_width" if "stance_width" in r.given else omega_key
        raise ScenarioError(
            path,
            key,
            f"at a COM height of {com_height:.3g} m the legs reach a stance at most "
            f"{robot_max_stance_width(com_height):.3g} m wide with the weight on one foot "
            f"(got stance_width = {robot.stance_width:g} m)",
        )
    if backend == "lip" and robot != defaults:
        raise ScenarioError(path, "robot", 'the [robot] table only applies to backend = "mujoco"')
    return robot


def read_recovery(top: _Reader, backend: str) -> RecoverySpec:
    """``[recovery]``: what counts as a physical recovery."""
    v = top.sub("recovery")
    rd = RecoverySpec()
    recovery = RecoverySpec(
        dcm_error=v.number("dcm_error", rd.dcm_error, low=0.0, strict_low=True),
        sole_slip=v.number("sole_slip", rd.sole_slip, low=0.0, strict_low=True),
        sole_tilt=v.number("sole_tilt", rd.sole_tilt, low=0.0, strict_low=True),
        swing_impulse=v.number("swing_impulse", rd.swing_impulse, low=0.0, strict_low=True),
        sole_overlap=v.number("sole_overlap", rd.sole_overlap, low=0.0),
    )
    v.done()
    if backend == "lip":
        for key in ("sole_slip", "sole_tilt", "swing_impulse", "sole_overlap"):
            if getattr(recovery, key) != getattr(rd, key):
                raise v.fail(
                    key,
                    'the point mass has no feet: on backend = "lip" only '
                    "recovery.dcm_error applies",
                )
    return recovery


def read_expect(top: _Reader) -> ExpectSpec:
    """``[expect]``: the outcome and the metric thresholds ``check`` holds a run to."""
    e = top.sub("expect")
    outcome = e.string("outcome", "recover", OUTCOMES)
    thresholds = {}
    for key in list(e.table):
        if key in EXPECT_THRESHOLDS:
            thresholds[key] = e.number(key, low=0.0)
    e.done()
    return ExpectSpec(outcome, thresholds)


def _bad(reader: _Reader, name: str, problem: str):
    raise reader.fail(name, problem)
