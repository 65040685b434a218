"""The project's exceptions: one root, subclasses that carry data.

Every exception biped-dcm defines is here and derives from :class:`BipedDCMError`, so a
caller can catch the package's errors with one ``except`` (the CLI does). Errors about a
value handed to the package (:class:`InputError` and its subclasses) are also
``ValueError``, so code that catches ``ValueError`` keeps working.

::

    BipedDCMError
    +-- ScenarioError        a scenario file: path, key, problem
    +-- ModelFileError       the robot's MJCF files: path, problem
    +-- InputError           a bad value handed to the API (also a ValueError): name
    |   +-- PlanError        footprints / times that make no DCM plan
    |   +-- LIPError         LIP parameters (com_height, gravity, omega)
    |   +-- ControllerError  controller kind and settings
    |   +-- SupportError     sole sizes, polygons, points to clamp
    |   +-- SwingError       swing-foot trajectory settings
    |   +-- IKInputError     IK targets, initial guess, settings, model layout
    +-- IKError              the IK did not converge: target, residual, time, iterations
    +-- WbcError             the whole-body QP had no solution
    +-- FallDetected         the robot fell: time, reason
"""

from __future__ import annotations

import os


class BipedDCMError(Exception):
    """Root of every error biped-dcm raises on purpose."""


class ScenarioError(BipedDCMError):
    """A scenario file is unreadable or invalid.

    Attributes:
        path: the scenario file.
        key: dotted key path inside the file (``"plan.step_time"``), or ``""``.
        problem: what is wrong and what is allowed.
    """

    def __init__(self, path: str, key: str, problem: str) -> None:
        self.path = str(path)
        self.key = key
        self.problem = problem
        where = f"{self.path}: {key}: " if key else f"{self.path}: "
        super().__init__(where + problem)

    def __reduce__(self):
        """Pickled with its arguments (it crosses process-pool boundaries)."""
        return (type(self), (self.path, self.key, self.problem))


class ModelFileError(BipedDCMError):
    """The robot's MJCF files cannot be found or do not describe the expected robot.

    Attributes:
        path: the file or folder concerned.
        problem: what is wrong.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):
        """Pickled with its arguments (it crosses process-pool boundaries)."""
        return (type(self), (self.path, self.problem))


class InputError(BipedDCMError, ValueError):
    """A value handed to the package's API is invalid (shape, finiteness, range, a name).

    Also a ``ValueError``. Scenario files are checked before any of these can occur, so
    from the CLI they mean a defect, not a bad file.

    Attributes:
        name: the argument or setting at fault (``"min_horizon"``), or ``""``.
    """

    def __init__(self, message: str, name: str = "") -> None:
        self.name = name
        super().__init__(message)

    def __reduce__(self):
        """Pickled with its arguments (it crosses process-pool boundaries)."""
        return (type(self), (str(self), self.name))


class PlanError(InputError):
    """Inputs that do not make a DCM plan (too few footprints, bad times)."""


class LIPError(InputError):
    """A LIP parameter (COM height, gravity, omega) is not a positive finite number."""


class ControllerError(InputError):
    """An unknown controller kind or an invalid controller setting."""


class SupportError(InputError):
    """An invalid sole size, polygon or point for the support-polygon geometry."""


class SwingError(InputError):
    """An invalid swing-foot trajectory setting (duration, clearance, fraction)."""


class IKInputError(InputError):
    """Malformed IK targets, initial guess or settings, or a model the IK cannot use."""


class IKError(BipedDCMError):
    """The inverse kinematics could not reach its targets.

    Attributes:
        target: which target failed (``"com"``, ``"swing_sole"``, ...).
        residual: the remaining error norm [m or rad].
        time: simulation time [s] or ``None`` outside a simulation.
        iterations: iterations spent.
    """

    def __init__(
        self,
        target: str,
        residual: float,
        time: float | None = None,
        iterations: int = 0,
        detail: str = "",
    ) -> None:
        self.target = target
        self.residual = float(residual)
        self.time = time
        self.iterations = iterations
        self.detail = detail
        at = f" at t={time:.3f} s" if time is not None else ""
        extra = f"; {detail}" if detail else ""
        super().__init__(
            f"IK did not converge on {target}{at}: residual {self.residual:.3e} "
            f"after {iterations} iterations{extra}"
        )

    def __reduce__(self):
        """Pickled with its arguments, so that it crosses a process pool's boundary (a
        worker's failed set-up reaches the parent as this error, not a broken pool)."""
        return (type(self), (self.target, self.residual, self.time, self.iterations, self.detail))


class WbcError(BipedDCMError):
    """The whole-body QP had no solution (a solver failure of the run)."""


class FallDetected(BipedDCMError):
    """The robot fell; carries when and why."""

    def __init__(self, time: float, reason: str) -> None:
        self.time = float(time)
        self.reason = reason
        super().__init__(f"fall at t={self.time:.3f} s: {reason}")

    def __reduce__(self):
        """Pickled with its arguments (it crosses process-pool boundaries)."""
        return (type(self), (self.time, self.reason))


class UsageError(BipedDCMError):
    """A command-line argument that cannot be used (the CLI's exit code 2)."""


class RunError(BipedDCMError):
    """A failure after the input was validated (the CLI's exit code 3)."""
