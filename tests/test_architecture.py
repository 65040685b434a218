"""The package's boundaries: which modules may import which heavy library."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "biped_dcm"

#: library -> the package paths (relative, as posix) allowed to import it.
ALLOWED = {
    "rerun": ("recording/",),
    # robot/limits.py reads the torque ranges and the friction off the compiled model.
    # sensing/ reads the robot's sensors out of MuJoCo's sensordata and estimates its state
    # through Pinocchio (the robot's own sensing, beside its backend).
    "mujoco": (
        "robot/model.py",
        "robot/limits.py",
        "backends/mujoco.py",
        "backends/mujoco_",
        "sensing/",
    ),  # fmt: skip
    # The MuJoCo backend's modules hand Pinocchio poses (pin.SE3) to the IK in robot/.
    "pinocchio": ("robot/", "backends/mujoco.py", "backends/mujoco_", "sensing/"),
    # The step adjuster's small QP (stepping/adapter.py) is solved by quadprog too.
    "quadprog": ("robot/", "stepping/adapter.py"),
    # Compiled kernels of the 1 kHz loop (IK step, whole-body QP) live beside their users.
    "numba": ("robot/",),
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


def test_heavy_libraries_stay_behind_their_boundaries():
    """rerun only in recording/, mujoco and pinocchio only in the robot and its backend."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        for lib in _imports(path) & set(ALLOWED):
            if not rel.startswith(ALLOWED[lib]):
                offenders.append(f"{rel} imports {lib}")
    assert not offenders, offenders


def test_the_method_modules_are_numpy_only():
    """The paper's math (LIP, planner, controllers, support, swing, gait) imports no simulator."""
    for name in ("lip", "planner", "controllers", "support", "swing", "gait"):
        libs = _imports(PACKAGE / f"{name}.py")
        assert not libs & {"mujoco", "pinocchio", "rerun", "quadprog", "numba"}, name


def test_the_loop_and_cli_know_no_simulator():
    """The closed loop and the CLI import no simulator library at module level."""
    for name in (
        "loop.py",
        "cli.py",
        "cli_run.py",
        "cli_output.py",
        "cli_signals.py",
        "cli_check.py",
        "results.py",
        "scenario.py",
    ):
        assert not _imports(PACKAGE / name) & {"mujoco", "pinocchio", "quadprog", "numba"}, name
