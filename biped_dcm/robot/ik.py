"""Whole-body IK with a given COM trajectory (eqs. 25, 26, 39; docs/design.md#whole-body-ik).

The paper's generalized-inverse iteration for the 12-DoF biped. Floating base ``o`` = the
pelvis. Limb 1 is the stance leg, its sole fixed at a world pose; limb 2 is the other leg.

Unknowns and constraints. Only the 12 joint angles are iterated. The base pose is not an
unknown: at every iterate it follows from the stance leg's forward kinematics,
``oMo = oM1 (oM1^o)^-1``, so the stance sole is exactly (to rounding) at its pose. Twelve
equations remain: trunk orientation held at ``base_rotation`` (3), whole-body COM (3),
swing sole pose (6).

The step is eq. (39) (:mod:`biped_dcm.robot.eq39`: the per-limb quantities, the
derivation and the readable numpy reference :func:`~biped_dcm.robot.eq39.eq39_step`). The
solver evaluates it in the pelvis frame (the equations are rotation-covariant,
``[R v]x = R [v]x R^T``), which saves rotating the Jacobians; its damped solves' singularity
measure, a 1-norm, is not rotation invariant, so the frame is part of the definition. A
step is capped (``max_joint_step``), clipped into the joint limits (the knee never goes
below 0) and halved until the residual norm decreases; if it cannot decrease, or
``max_iterations`` are spent, :class:`~biped_dcm.errors.IKError` names the target furthest
beyond its tolerance.

Implementation. :class:`WholeBodyIK` runs the Pinocchio pass in Python and everything else
in compiled kernels (:mod:`biped_dcm.robot.ik_kernels`: no BLAS, bit-identical across
processes), held by the tests to the numpy reference.

What the IK is asked and what it answers (:class:`IKTargets`, :class:`IKResult`) is in
:mod:`biped_dcm.robot.ik_targets`.

Double support: either leg may be limb 1; pass the other sole's fixed pose as
``swing_sole``. The constraint set, hence the solution, is the same either way.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from biped_dcm.errors import IKError, IKInputError
from biped_dcm.gait import other
from biped_dcm.robot import ik_kernels as kernels
from biped_dcm.robot.eq39 import LimbKinematics, damped_solve, eq39_step
from biped_dcm.robot.ik_targets import TARGETS, IKResult, IKTargets
from biped_dcm.robot.layout import Buffer
from biped_dcm.robot.model import LEG_JOINTS, SIDES, RobotModel

__all__ = [
    "TARGETS",
    "IKResult",
    "IKTargets",
    "LimbKinematics",
    "WholeBodyIK",
    "damped_solve",
    "eq39_step",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_IDENTITY3 = np.eye(3)
_IDENTITY3.setflags(write=False)
_UNITS = ("rad", "m", "m", "rad")
_REASONS = {
    kernels.FAIL_ITERATIONS: "iteration limit reached",
    kernels.FAIL_NON_FINITE: "non-finite step",
    kernels.FAIL_STUCK: "the residual stopped decreasing",
}


def _leg_slice(robot: RobotModel, side: str, idx: np.ndarray) -> slice:
    names = list(robot.joint_names)
    ids = [int(idx[names.index(j)]) for j in LEG_JOINTS[side]]
    if ids != list(range(ids[0], ids[0] + 6)):
        raise IKInputError(f"the {side} leg's Pinocchio indices are not contiguous: {ids}")
    return slice(ids[0], ids[0] + 6)


class WholeBodyIK:
    """The paper's COM + swing-sole IK (eq. 39) with the stance sole fixed, trunk upright.

    Holds its own Pinocchio data: one instance per thread. The closed loop calls
    :meth:`solve` every tick, warm-started from the previous solution.

    Args:
        robot: the model (:func:`~biped_dcm.robot.model.robot_model`).
        max_iterations: updates allowed per solve, >= 1.
        tolerance: COM and swing-sole position tolerance [m], > 0.
        rotation_tolerance: swing-sole and trunk orientation tolerance [rad], > 0.
        max_joint_step: largest joint change of one update [rad]; a longer step is
            scaled down to it.
        singular_threshold: smallest-singular-value estimate below which the 6 x 6
            solves are damped (:func:`damped_solve`); 0.01 is reached at a knee of
            about 0.1 rad.
        max_damping: the damping at an exactly singular matrix.
        max_halvings: step halvings tried before the residual is declared stuck.
        accept_tolerance, accept_rotation_tolerance: where the iteration stops short of
            the tolerances (its limit, or no more decrease), its last iterate is still
            the answer (``converged = False``) if every position residual is within
            ``accept_tolerance`` [m] and every orientation residual within
            ``accept_rotation_tolerance`` [rad]; None (the default): no such answer, the
            stop raises :class:`~biped_dcm.errors.IKError`.

    Raises:
        IKInputError: a setting out of range.
    """

    def __init__(
        self,
        robot: RobotModel,
        max_iterations: int = 20,
        tolerance: float = 1e-5,
        rotation_tolerance: float = 1e-5,
        max_joint_step: float = 0.5,
        singular_threshold: float = 0.01,
        max_damping: float = 0.01,
        max_halvings: int = 8,
        accept_tolerance: float | None = None,
        accept_rotation_tolerance: float | None = None,
    ) -> None:
        for name, value in (
            ("max_iterations", max_iterations),
            ("tolerance", tolerance),
            ("rotation_tolerance", rotation_tolerance),
            ("max_joint_step", max_joint_step),
        ):
            if not value > 0:
                raise IKInputError(f"{name} must be > 0, got {value!r}", name)
        if not (singular_threshold >= 0 and max_damping >= 0 and max_halvings >= 0):
            raise IKInputError("singular_threshold, max_damping and max_halvings must be >= 0")
        self.robot = robot
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self.rotation_tolerance = float(rotation_tolerance)
        self.max_joint_step = float(max_joint_step)
        self.damping = (float(singular_threshold), float(max_damping))
        self.max_halvings = int(max_halvings)
        self._model = model = robot.pin_model
        self._data = model.createData()
        self._sq = {s: _leg_slice(robot, s, robot.pin_idx_q) for s in SIDES}
        self._sv = {s: _leg_slice(robot, s, robot.pin_idx_v) for s in SIDES}
        # Joint limits and names in limb order [limb 1, limb 2], per stance.
        self._lower = {
            s: np.concatenate([model.lowerPositionLimit[self._sq[x]] for x in (s, other(s))])
            for s in SIDES
        }
        self._upper = {
            s: np.concatenate([model.upperPositionLimit[self._sq[x]] for x in (s, other(s))])
            for s in SIDES
        }
        self._names = {s: LEG_JOINTS[s] + LEG_JOINTS[other(s)] for s in SIDES}
        self._tol = np.array((rotation_tolerance, tolerance, tolerance, rotation_tolerance))
        a_pos, a_rot = accept_tolerance, accept_rotation_tolerance
        a_pos = tolerance if a_pos is None else a_pos
        a_rot = rotation_tolerance if a_rot is None else a_rot
        if not (a_pos >= tolerance and a_rot >= rotation_tolerance):
            raise IKInputError(
                f"the acceptance bounds ({a_pos!r} m, {a_rot!r} rad) must be at least the "
                f"tolerances ({tolerance!r} m, {rotation_tolerance!r} rad)",
                "accept_tolerance",
            )
        #: The acceptance bounds of a stopped iteration, in the residuals' order (base
        #: rotation, COM, swing position, swing rotation); the tolerances: none.
        self.accept = np.array((a_rot, a_pos, a_pos, a_rot))
        self._accepting = bool(np.any(self.accept > self._tol))
        self._q = pin.neutral(model)  # base at the identity; joints written in place
        self._setup_kernels()

    def _setup_kernels(self) -> None:
        """The compiled solver's state (:mod:`biped_dcm.robot.ik_kernels`) and Pinocchio views."""
        model, data, fids = self._model, self._data, self.robot.sole_frame_ids
        q0 = {s: self._sq[s].start for s in SIDES}
        v0 = {s: self._sv[s].start for s in SIDES}
        first = min(q0.values())
        if sorted(q0.values()) != [first, first + 6] or first + 12 != model.nq:
            raise IKInputError(f"the legs' joints are not the last 12 of q: {q0}")
        self._buffer = Buffer(kernels.IK_STATE)
        st = self._buffer.view  # the solver's state by field (views of its memory)
        st.threshold[...], st.max_damping[...] = self.damping
        st.max_step[...] = self.max_joint_step
        st.tol2[:] = np.square(self._tol)
        st.lower[:] = model.lowerPositionLimit[first:]
        st.upper[:] = model.upperPositionLimit[first:]
        st.q_left[...], st.q_right[...] = q0["left"], q0["right"]
        st.v_left[...], st.v_right[...] = v0["left"], v0["right"]
        st.max_iterations[...] = self.max_iterations
        st.max_halvings[...] = self.max_halvings
        self._history = np.zeros(self.max_iterations + 1)
        # Read after every solve.
        self._errors, self._iterations, self._joints = st.errors, st.iterations, st.joints
        self._stance_index = {s: i for i, s in enumerate(SIDES)}
        # The configuration Pinocchio's data hold (NaN: none yet): a solve that starts from
        # it (the closed loop's warm start) needs no Pinocchio pass for its first evaluation.
        self._q_eval = np.full(model.nq, np.nan)
        self._q_out = self._q.copy()
        # Pinocchio's output arrays, which its algorithms rewrite in place (views).
        self._fid_left, self._fid_right = fids["left"], fids["right"]
        self._pass()
        self._views = (
            data.J,
            data.Jcom,
            data.com[0],
            data.oMf[fids["left"]].translation,
            data.oMf[fids["left"]].rotation,
            data.oMf[fids["right"]].translation,
            data.oMf[fids["right"]].rotation,
        )
        self._start_args = (self._buffer.array, self._q, self._q_eval)
        self._resume_args = (
            self._buffer.array, self._history, self._q, self._q_eval, *self._views, self._q_out
        )  # fmt: skip
        # Compile, or load from numba's cache, now rather than at the first tick: a solve
        # at the neutral posture's own targets (no iteration; the kernels are compiled whole).
        q = self._q
        res = self.solve_trusted(
            "left",
            data.oMf[fids["left"]].rotation.copy(),
            data.oMf[fids["left"]].translation.copy(),
            data.com[0].copy(),
            data.oMf[fids["right"]].rotation.copy(),
            data.oMf[fids["right"]].translation.copy(),
            q.copy(),
        )
        assert res.iterations == 0 and np.array_equal(res.q[7:], q[7:]), res

    # ------------------------------------------------------------------ kinematics

    def _pass(self) -> None:
        """The Pinocchio pass at ``self._q`` (base at the identity): joint Jacobians, the
        sole placements, the COM and its Jacobian, into ``self._data``."""
        m, d = self._model, self._data
        pin.computeJointJacobians(m, d, self._q)
        pin.updateFramePlacement(m, d, self._fid_left)
        pin.updateFramePlacement(m, d, self._fid_right)
        pin.jacobianCenterOfMass(m, d, True)

    def _in_base(self, joints: np.ndarray, stance: str) -> LimbKinematics:
        """:class:`LimbKinematics` in the pelvis frame (base at the identity).

        Args:
            joints: ``(12,)`` [limb 1, limb 2] joint angles [rad].
        """
        m, d, fids = self._model, self._data, self.robot.sole_frame_ids
        swing = other(stance)
        s1, s2 = self._sv[stance], self._sv[swing]
        self._q[self._sq[stance]] = joints[:6]
        self._q[self._sq[swing]] = joints[6:]
        self._pass()
        self._q_eval[:] = self._q
        return LimbKinematics(
            stance=stance,
            com=d.com[0].copy(),
            r1=d.oMf[fids[stance]].translation.copy(),
            r2=d.oMf[fids[swing]].translation.copy(),
            J1=pin.getFrameJacobian(m, d, fids[stance], _LWA)[:, s1],
            J2=pin.getFrameJacobian(m, d, fids[swing], _LWA)[:, s2],
            Jc1=d.Jcom[:, s1].copy(),
            Jc2=d.Jcom[:, s2].copy(),
        )

    def limb_kinematics(self, q: np.ndarray, stance: str) -> LimbKinematics:
        """The per-limb quantities, world orientation, at a full configuration ``q``.

        Args:
            q: ``(19,)`` Pinocchio configuration (any base pose).
            stance: the leg taken as limb 1.
        """
        q = np.asarray(q, dtype=float)
        base = pin.XYZQUATToSE3(q[:7])
        R, p = base.rotation.copy(), base.translation.copy()
        joints = np.concatenate((q[self._sq[stance]], q[self._sq[other(stance)]]))
        k = self._in_base(joints, stance)

        def rot6(J: np.ndarray) -> np.ndarray:
            return np.vstack((R @ J[:3], R @ J[3:]))

        return LimbKinematics(
            stance=stance,
            com=p + R @ k.com,
            r1=p + R @ k.r1,
            r2=p + R @ k.r2,
            J1=rot6(k.J1),
            J2=rot6(k.J2),
            Jc1=R @ k.Jc1,
            Jc2=R @ k.Jc2,
        )

    # ------------------------------------------------------------------ solver

    def solve(self, targets: IKTargets, q_init: np.ndarray, time: float | None = None) -> IKResult:
        """Joint angles that put the COM and the swing sole on their references.

        Args:
            targets: the references.
            q_init: ``(19,)`` initial guess, normally the previous solution; only its
                joints are used, clipped into the joint limits.
            time: simulation time [s], for the error message only.

        Returns:
            The solution, all four residuals within their tolerances.

        Raises:
            IKError: the residual stopped decreasing or ``max_iterations`` were spent;
                ``target`` is the residual furthest beyond its tolerance (``"com"``,
                ``"swing_sole"``, ``"swing_sole_rotation"`` or ``"base_rotation"``), the
                detail lists all four and the joints at their limits.
            IKInputError: ``q_init`` is not a finite (19,) vector.
        """
        q_init = np.asarray(q_init, dtype=float)
        if q_init.shape != (self._model.nq,) or not math.isfinite(q_init.sum()):
            msg = f"q_init must be a finite ({self._model.nq},) configuration"
            raise IKInputError(msg, "q_init")
        return self.solve_trusted(
            targets.stance,
            targets.stance_sole.rotation,
            targets.stance_sole.translation,
            targets.com,
            targets.swing_sole.rotation,
            targets.swing_sole.translation,
            q_init,
            time,
            targets.base_rotation,
        )

    def solve_trusted(
        self,
        stance: str,
        stance_rotation: np.ndarray,
        stance_position: np.ndarray,
        com: np.ndarray,
        swing_rotation: np.ndarray,
        swing_position: np.ndarray,
        q_init: np.ndarray,
        time: float | None = None,
        base_rotation: np.ndarray = _IDENTITY3,
    ) -> IKResult:
        """:meth:`solve` for the 1 kHz loop: the targets as arrays, not checked.

        Args:
            stance: ``"left"`` or ``"right"`` (limb 1).
            stance_rotation, stance_position: the stance sole's world pose, (3, 3), (3,).
            com: ``(3,)`` COM reference [m].
            swing_rotation, swing_position: the other sole's world pose reference.
            q_init: ``(19,)`` finite float64 initial guess (only its joints are used).
            time, base_rotation: as for :meth:`solve` / :class:`IKTargets`.

        The caller guarantees what :class:`IKTargets` and :meth:`solve` check (finite
        float64 arrays, shapes, a rotation); the result and the errors are those of
        :meth:`solve`.

        The iteration (in :func:`biped_dcm.robot.ik_kernels.resume`, between Pinocchio
        passes): from the initial joints clipped into the limits, while a residual is
        beyond its tolerance, take the eq. (39) step :func:`eq39_step` (pelvis frame),
        scaled so that no joint moves more than ``max_joint_step``, and halve it (at most
        ``max_halvings`` times) until the clipped trial point lowers the residual norm.
        """
        if kernels.start(
            self._stance_index[stance],
            stance_rotation,
            stance_position,
            com,
            swing_rotation,
            swing_position,
            base_rotation,
            q_init,
            *self._start_args,
        ):
            self._pass()
        status = kernels.resume(*self._resume_args)
        while status == kernels.NEED_PASS:
            self._pass()
            status = kernels.resume(*self._resume_args)
        errors = self._errors.tolist()  # base rotation, com, swing position, swing rotation
        iterations = int(self._iterations)
        converged = status == kernels.CONVERGED
        accepted = (
            not converged
            and self._accepting
            and status != kernels.FAIL_NON_FINITE
            and all(e <= a for e, a in zip(errors, self.accept.tolist(), strict=True))
        )
        if accepted:
            kernels.write_solution(self._buffer.array, self._q_out)
        if converged or accepted:
            return IKResult(
                q=self._q_out.copy(),
                iterations=iterations,
                com_error=errors[1],
                swing_position_error=errors[2],
                swing_rotation_error=errors[3],
                base_rotation_error=errors[0],
                history=tuple(self._history[: iterations + 1].tolist()),
                converged=converged,
            )
        self._fail(
            self._joints.copy(), stance, np.array(errors), time, iterations, _REASONS[status]
        )

    def _fail(self, joints, stance, errors, time, iterations, reason: str) -> None:
        worst = int(np.argmax(errors / self._tol))
        parts = [f"{n} {v:.3e} {u}" for n, v, u in zip(TARGETS, errors, _UNITS, strict=True)]
        lower, upper = self._lower[stance], self._upper[stance]
        at_limit = [
            f"{n}={v:.3f}"
            for n, v, lo, hi in zip(self._names[stance], joints, lower, upper, strict=True)
            if v <= lo + 1e-9 or v >= hi - 1e-9
        ]
        detail = f"{reason}; residuals: " + ", ".join(parts)
        if at_limit:
            detail += "; joints at their limits: " + ", ".join(at_limit)
        raise IKError(TARGETS[worst], float(errors[worst]), time, iterations, detail)
