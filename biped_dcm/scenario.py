"""Scenario files: TOML -> validated, frozen dataclasses (those:
:mod:`biped_dcm.scenario_spec`).

Every key is documented in ``scenarios/README.md``. Validation happens here (the file,
its name and backend; each table by its reader in :mod:`biped_dcm.scenario_tables`),
once, at the boundary: an invalid file raises :class:`~biped_dcm.errors.ScenarioError`
naming the file, the dotted key path and what is allowed. Nothing downstream
re-checks the values.
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from biped_dcm.controllers import CONTROLLER_KINDS
from biped_dcm.errors import ScenarioError, UsageError
from biped_dcm.scenario_reader import MAX_TEXT, _Reader, show
from biped_dcm.scenario_spec import (
    BACKENDS,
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
    Scenario,
    SimSpec,
)
from biped_dcm.scenario_tables import (  # the bounds, importable from here too
    COM_HEIGHT,
    MAX_COORD,
    MAX_FILE_BYTES,
    MAX_FOOTSTEPS,
    MAX_NAME,
    MAX_PUSHES,
    MAX_TICKS,
    NAME_PATTERN,
    ROBOT_MASS,
    ROBOT_MAX_STEP,
    ROBOT_MIN_SWING,
    ROBOT_SOLE,
    ROBOT_STANCE_WIDTH,
    WHOLE_BODY_QP_KEYS,
    read_controller,
    read_expect,
    read_model,
    read_plan,
    read_pushes,
    read_recovery,
    read_robot,
    read_sim,
    robot_max_stance_width,
)
from biped_dcm.sensing.settings import parse_sensing
from biped_dcm.stepping.settings import parse_stepping

__all__ = [
    "BACKENDS",
    "COM_HEIGHT",
    "MAX_COORD",
    "MAX_FILE_BYTES",
    "MAX_FOOTSTEPS",
    "MAX_NAME",
    "MAX_PUSHES",
    "MAX_TICKS",
    "ROBOT_MASS",
    "ROBOT_MAX_STEP",
    "ROBOT_MIN_SWING",
    "ROBOT_SOLE",
    "ROBOT_STANCE_WIDTH",
    "WHOLE_BODY_QP_KEYS",
    "robot_max_stance_width",
    "CONTROLLER_KINDS",
    "MAX_TEXT",
    "EXPECT_THRESHOLDS",
    "JOINT_LEVELS",
    "OUTCOMES",
    "ControllerSpec",
    "ExpectSpec",
    "ModelSpec",
    "PlanSpec",
    "PushSpec",
    "ROBOT_ONLY_TABLES",
    "RecoverySpec",
    "RobotSpec",
    "Scenario",
    "SimSpec",
    "apply_overrides",
    "find_scenarios",
    "load_scenario",
    "parse_scenario",
    "safe_name",
]


#: The tables only a robot scenario (``backend = "mujoco"``) may have.
ROBOT_ONLY_TABLES = ("robot", "sensing")
#: The keys of the whole-body QP, which only the torque joint level has.
TORQUE_ONLY_KEYS = tuple(f"robot.{key}" for key in WHOLE_BODY_QP_KEYS)


def setting_key(setting: str) -> str:
    """The ``TABLE.KEY`` of a ``TABLE.KEY=VALUE`` setting."""
    return setting.partition("=")[0].strip()


def robot_only(setting: str) -> bool:
    """Whether a ``TABLE.KEY=VALUE`` setting is of a table only the robot has."""
    return setting_key(setting).split(".")[0] in ROBOT_ONLY_TABLES


def safe_name(text: str) -> str:
    """``text`` turned into a name that is a plain file name (for names from file stems)."""
    name = re.sub(r"[^\w.+-]", "_", text)[:MAX_NAME].lstrip("._-")
    return name or "scenario"


def apply_overrides(doc: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """``doc`` (a parsed scenario file, changed in place and returned) with each
    ``TABLE.KEY=VALUE`` of ``overrides`` set, VALUE a TOML value (``0.05``, ``true``,
    ``"tracking"``, ``[40.0, 0.0]``); tables missing from the file are created. The
    values are validated afterwards with the rest, by :func:`parse_scenario`.

    Raises:
        UsageError: a setting that is not ``TABLE.KEY=VALUE``, a VALUE that is not TOML,
            or a path through a key that is not a table (e.g. into ``[[push]]``).
    """
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        path = key.split(".")
        if not sep or not all(part.strip() for part in path):
            raise UsageError(f"--set {item!r}: expected TABLE.KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            raise UsageError(
                f"--set {key}: {text!r} is not a TOML value (numbers as 0.05, booleans "
                'as true, text in quotes as "tracking", arrays as [40.0, 0.0])'
            ) from None
        table = doc
        for depth, name in enumerate(path[:-1]):
            table = table.setdefault(name, {})
            if not isinstance(table, dict):
                where = ".".join(path[: depth + 1])
                raise UsageError(f"--set {key}: {where!r} is not a table")
        table[path[-1]] = value
    return doc


def _apply_where_applicable(doc: dict[str, Any], overrides: tuple[str, ...]) -> tuple[str, ...]:
    """Set over ``doc`` those of ``overrides`` that apply to it and return them: the robot's
    own tables' settings only on a robot scenario, and the whole-body QP's
    (:data:`TORQUE_ONLY_KEYS`) only at the torque joint level. Each is judged after the
    settings it depends on (a setting may change the backend or the joint level)."""
    common = tuple(o for o in overrides if not robot_only(o))
    apply_overrides(doc, common)
    if doc.get("backend") != "mujoco":
        return common
    robot = tuple(o for o in overrides if robot_only(o) and setting_key(o) not in TORQUE_ONLY_KEYS)
    apply_overrides(doc, robot)
    table = doc.get("robot")
    joint_level = table.get("joint_level", "torque") if isinstance(table, dict) else "torque"
    if joint_level == "position":
        return tuple(o for o in overrides if setting_key(o) not in TORQUE_ONLY_KEYS)
    apply_overrides(doc, tuple(o for o in overrides if setting_key(o) in TORQUE_ONLY_KEYS))
    return overrides


def load_scenario(
    path: str | Path, overrides: Sequence[str] = (), where_applicable: bool = False
) -> Scenario:
    """Read and validate a scenario file, with ``overrides`` (``TABLE.KEY=VALUE``, see
    :func:`apply_overrides`) set over it. ``where_applicable`` (``check --set``, one set
    of settings over many files): the settings of the robot's own tables
    (:data:`ROBOT_ONLY_TABLES`) are left out for a point-mass scenario, and those of the
    whole-body QP (:data:`TORQUE_ONLY_KEYS`) for one at the position joint level,
    instead of being errors; :attr:`Scenario.overrides` lists those applied.

    Raises:
        ScenarioError: unreadable file, TOML syntax error, unknown key, wrong type or
            value; the message names the file, the key path and what is allowed (and
            says so where the key was set by ``--set``).
        UsageError: a malformed override.
    """
    path = Path(path)
    where = str(path)
    try:
        with path.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(where, "(file)", f"cannot read file: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(where, "(file)", f"larger than {MAX_FILE_BYTES} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            where,
            "(file)",
            f"not UTF-8 text (byte {exc.start}: {data[exc.start : exc.start + 1]!r})",
        ) from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\s*\((at line \d+, column \d+|at end of document)\)$", msg)
        loc = m.group(1)[3:] if m else "(toml)"
        raise ScenarioError(
            where, loc, f"TOML syntax error: {msg[: m.start()] if m else msg}"
        ) from None
    except RecursionError:
        raise ScenarioError(where, "(toml)", "arrays or tables nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise ScenarioError(
            where, "(toml)", f"TOML value not readable: {show(str(exc), 120)}"
        ) from None
    overrides = tuple(overrides)
    if where_applicable:
        overrides = _apply_where_applicable(doc, overrides)
    else:
        apply_overrides(doc, overrides)
    try:
        scenario = parse_scenario(doc, where, text)
    except RecursionError:
        raise ScenarioError(where, "(toml)", "arrays or tables nested too deeply") from None
    except ScenarioError as exc:
        given = [setting_key(o) for o in overrides]
        if exc.key and any(
            exc.key == k or exc.key.startswith(k + ".") or k.startswith(exc.key + ".")
            for k in given
        ):
            raise ScenarioError(exc.path, f"{exc.key} (from --set)", exc.problem) from None
        raise
    if overrides:
        scenario = Scenario(**{**scenario.__dict__, "overrides": overrides})
    return scenario


def parse_scenario(doc: dict[str, Any], path: str = "<scenario>", source: str = "") -> Scenario:
    """Validate an already-parsed TOML document (see :func:`load_scenario`)."""
    top = _Reader(path, doc)
    if top.has("name"):
        name = top.string("name", max_len=MAX_NAME)
        if not NAME_PATTERN.fullmatch(name):
            raise top.fail(
                "name",
                "must be a plain file name: letters, digits, '_', '-', '+', '.', "
                f"starting with a letter or digit (got {show(name)})",
            )
    else:
        name = safe_name(Path(path).stem)
    description = top.string("description", "")
    backend = top.string("backend", "lip", BACKENDS)
    robot_backend = backend == "mujoco"

    model, omega_key = read_model(top, backend)
    plan = read_plan(top, robot_backend)
    controller = read_controller(top, model, robot_backend)
    sim = read_sim(top, backend, plan, path)
    run_time = len(plan.footsteps) * plan.step_time + sim.settle
    pushes = read_pushes(top, backend, run_time, path)
    robot = read_robot(top, backend, model, omega_key, path)
    sensing = parse_sensing(top.sub("sensing"), backend, sim.dt)
    stepping = parse_stepping(top.sub("stepping"), sim.dt)
    recovery = read_recovery(top, backend)
    expect = read_expect(top)
    top.done()

    return Scenario(
        path=path,
        name=name,
        description=description,
        backend=backend,
        model=model,
        plan=plan,
        controller=controller,
        pushes=pushes,
        sim=sim,
        expect=expect,
        robot=robot,
        recovery=recovery,
        sensing=sensing,
        stepping=stepping,
        source=source,
    )


def find_scenarios(paths: list[str | Path]) -> list[Path]:
    """Every ``*.toml`` under the given files/folders, sorted, de-duplicated.

    Folders are walked without following symbolic links to folders (a link loop is
    harmless); a ``*.toml`` that is a broken or looping link is listed, so that loading
    it reports it.

    Raises:
        ScenarioError: a path that does not exist.
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            for folder, dirs, files in os.walk(p, onerror=None, followlinks=False):
                dirs.sort()
                found.extend(Path(folder) / f for f in sorted(files) if f.endswith(".toml"))
        elif p.exists() or p.is_symlink():
            found.append(p)
        else:
            raise ScenarioError(str(p), "(file)", "no such file or directory")
    seen: set[Path] = set()
    unique = []
    for p in found:
        try:
            real = p.resolve(strict=False)
        except (OSError, RuntimeError):  # a link loop: keep it, loading reports it
            real = p.absolute()
        if real not in seen:
            seen.add(real)
            unique.append(p)
    return unique
