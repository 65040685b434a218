"""One error hierarchy: every exception the package defines derives from BipedDCMError."""

from __future__ import annotations

import ast
import builtins
import importlib
import inspect
import pkgutil
from pathlib import Path

import pytest

import biped_dcm
from biped_dcm import errors
from biped_dcm.errors import BipedDCMError, InputError

PACKAGE_DIR = Path(biped_dcm.__file__).parent

#: Modules whose public functions validate their arguments: they raise project errors only.
VALIDATING_MODULES = (
    "checks.py",
    "controllers.py",
    "lip.py",
    "planner.py",
    "support.py",
    "swing.py",
    "robot/ik.py",
)

BUILTIN_EXCEPTIONS = {
    name
    for name, obj in vars(builtins).items()
    if isinstance(obj, type) and issubclass(obj, BaseException)
}


def package_modules() -> list:
    """Every module of the package, imported."""
    names = [m.name for m in pkgutil.walk_packages(biped_dcm.__path__, "biped_dcm.")]
    return [importlib.import_module(name) for name in ["biped_dcm", *names]]


def defined_exceptions() -> dict[str, type]:
    """``{qualified name: class}`` of every exception class defined in the package."""
    found = {}
    for module in package_modules():
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, BaseException) and obj.__module__ == module.__name__:
                found[f"{module.__name__}.{obj.__qualname__}"] = obj
    return found


def test_every_package_exception_derives_from_the_root():
    """Each exception class defined anywhere in biped_dcm is a BipedDCMError."""
    found = defined_exceptions()
    assert "biped_dcm.errors.WbcError" in found and "biped_dcm.errors.ModelFileError" in found
    outside = sorted(name for name, cls in found.items() if not issubclass(cls, BipedDCMError))
    assert not outside, outside


def test_exceptions_are_defined_in_errors_only():
    """The hierarchy lives in one module; other modules only re-export its classes."""
    found = defined_exceptions()
    assert all(name.startswith("biped_dcm.errors.") for name in found), sorted(found)


def test_old_import_locations_still_work():
    """ModelFileError and WbcError stay importable where they were defined before."""
    from biped_dcm.robot.model import ModelFileError
    from biped_dcm.robot.wbc import WbcError

    assert ModelFileError is errors.ModelFileError and WbcError is errors.WbcError


def test_input_errors_are_value_errors():
    """Every InputError subclass is also a ValueError, so `except ValueError` still works."""
    subclasses = [cls for cls in vars(errors).values()
                  if isinstance(cls, type) and issubclass(cls, InputError)]  # fmt: skip
    assert len(subclasses) >= 7
    for cls in subclasses:
        assert issubclass(cls, ValueError) and issubclass(cls, BipedDCMError), cls


@pytest.mark.parametrize("relpath", VALIDATING_MODULES)
def test_validating_modules_raise_project_errors(relpath: str):
    """No `raise ValueError(...)` (or any builtin exception) in the validating modules."""
    tree = ast.parse((PACKAGE_DIR / relpath).read_text())
    bare = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(exc, ast.Name) and exc.id in BUILTIN_EXCEPTIONS:
                bare.append(f"{relpath}:{node.lineno} raise {exc.id}")
    assert not bare, bare


@pytest.mark.parametrize(
    ("call", "cls", "name"),
    [
        ("controllers.make_controller('pid')", "ControllerError", "kind"),
        ("controllers.Tracking(b=1.0)", "ControllerError", "b"),
        ("controllers.EndOfStep(min_horizon=float('nan'))", "ControllerError", "min_horizon"),
        ("lip.omega_from_com_height(-1.0)", "LIPError", "com_height"),
        ("lip.com_height_from_omega('fast')", "LIPError", "omega"),
        ("support.sole_corners((0.0, 0.0), 0.0, -0.2, 0.1)", "SupportError", ""),
        ("swing.SwingTrajectory((0, 0, 0), (1, 0, 0), 0.0, 0.0, 0.05)", "SwingError", "duration"),
        ("planner.DcmPlan([[0.0, 0.0]], 1.0, 4.0)", "PlanError", ""),
    ],
)
def test_bad_arguments_raise_the_module_error(call: str, cls: str, name: str):
    """Each validating module raises its own error class, naming the argument at fault."""
    from biped_dcm import controllers, lip, planner, support, swing

    namespace = {
        "controllers": controllers, "lip": lip, "planner": planner, "support": support,
        "swing": swing,
    }  # fmt: skip
    with pytest.raises(getattr(errors, cls)) as info:
        eval(call, namespace)
    assert info.value.name == name


def test_ik_error_crosses_a_process_boundary():
    """An IK failure in a worker's set-up (the weight shift) reaches the parent as itself:
    pickled and unpickled it keeps its fields and its message (a process pool unpickles
    a worker's exception; without this it broke the pool instead)."""
    import pickle

    from biped_dcm.errors import IKError

    e = IKError("com", 2.5e-3, time=1.25, iterations=4, detail="the residual stopped")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is IKError and str(back) == str(e)
    assert (back.target, back.residual, back.time, back.iterations, back.detail) == (
        "com",
        2.5e-3,
        1.25,
        4,
        "the residual stopped",
    )


@pytest.mark.parametrize(
    "error, fields",
    [
        (
            ("ScenarioError", ("s.toml", "plan.step_time", "must be > 0")),
            ("path", "key", "problem"),
        ),
        (("ModelFileError", ("biped.xml", "sensor 'imu_gyro' missing")), ("path", "problem")),
        (("FallDetected", (2.5, "pelvis at 0.4 m")), ("time", "reason")),
        (("ControllerError", ("b must be > 1", "b")), ("name",)),
    ],
)
def test_errors_with_arguments_cross_a_process_boundary(error, fields):
    """Every error built from arguments survives pickling (a sweep's process pool or a
    Dask worker sends it back to the parent) with its message and its fields."""
    import pickle

    name, args = error
    e = getattr(errors, name)(*args)
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is type(e) and str(back) == str(e)
    assert all(getattr(back, f) == getattr(e, f) for f in fields)
