"""The project's exceptions: one root, subclasses that carry data."""

from __future__ import annotations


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


class PlanError(BipedDCMError):
    """Inputs that do not make a DCM plan (too few footprints, bad times)."""


class IKError(BipedDCMError):
    """The inverse kinematics could not reach its targets.

    Attributes:
        target: which target failed (``"com"``, ``"swing_sole"``, ...).
        residual: the remaining error norm [m or rad].
        time: simulation time [s] or ``None`` outside a simulation.
        iterations: iterations spent.
    """

    def __init__(
        self, target: str, residual: float, time: float | None = None, iterations: int = 0,
        detail: str = "",
    ) -> None:
        self.target = target
        self.residual = float(residual)
        self.time = time
        self.iterations = iterations
        at = f" at t={time:.3f} s" if time is not None else ""
        extra = f"; {detail}" if detail else ""
        super().__init__(
            f"IK did not converge on {target}{at}: residual {self.residual:.3e} "
            f"after {iterations} iterations{extra}"
        )


class FallDetected(BipedDCMError):
    """The robot fell; carries when and why."""

    def __init__(self, time: float, reason: str) -> None:
        self.time = float(time)
        self.reason = reason
        super().__init__(f"fall at t={self.time:.3f} s: {reason}")
