"""The whole-body QP's data (:mod:`biped_dcm.robot.wbc`): the Pinocchio arrays its kernels
read, the preallocated workspace of one stance layout, and the fallback solver
(quadprog) for the rare QP the compiled active-set iteration does not finish.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import quadprog

from biped_dcm.errors import WbcError
from biped_dcm.robot import qp_kernels as kern
from biped_dcm.robot.model import SIDES


@dataclass
class WbcSolution:
    """One QP solve: views of the controller's buffers, one set per layout (one or two
    stance feet, a swing task or not), overwritten by the next solve of the same layout
    (the backend uses them within the tick; copy what must be kept).

    Attributes:
        tau: joint torques (12,) [N m] in MuJoCo actuator order.
        dv: generalized acceleration (18,) (Pinocchio order).
        cop: CoP of the solved forces (2,) [m]: the ZMP sent to the feet (the command
            plus the multibody offset when ``lip_exact``).
        forces: corner forces (k, 3) [N], world frame.
    """

    tau: np.ndarray
    dv: np.ndarray
    cop: np.ndarray
    forces: np.ndarray


class PinocchioArrays(NamedTuple):
    """The arrays of a ``pin.Data`` the QP kernel reads (qp_kernels.tick, in its argument
    order): views that Pinocchio rewrites in place (fixed-size members of ``data``,
    allocated once), so they stay valid while ``data`` lives. Matrices (3, 3), (6, nv),
    (nv, nv); positions (3,); spatial velocities and accelerations (6,) (linear, angular).
    """

    M: np.ndarray  # data.M, the mass matrix (upper triangle and lower after computeAllTerms)
    nle: np.ndarray  # data.nle
    J: np.ndarray  # data.J, the joint Jacobians (world frame)
    R_base: np.ndarray  # data.oMi[1]: the base joint's rotation and position
    p_base: np.ndarray
    Ag: np.ndarray  # data.Ag, data.dAg: the centroidal map and its rate
    dAg: np.ndarray
    R_left: np.ndarray  # data.oMf[left sole]
    p_left: np.ndarray
    R_left_joint: np.ndarray  # data.oMi, data.v, data.a of the left sole's joint
    v_left_joint: np.ndarray
    a_left_joint: np.ndarray
    R_right: np.ndarray  # the same of the right sole
    p_right: np.ndarray
    R_right_joint: np.ndarray
    v_right_joint: np.ndarray
    a_right_joint: np.ndarray


def pinocchio_arrays(
    model: pin.Model, data: pin.Data, sole_frame_ids: dict[str, int]
) -> PinocchioArrays:
    """The views of ``data`` the kernel reads (:class:`PinocchioArrays`).

    Passed to the kernel as arrays (not as their addresses): the 17 arguments cost a tick
    ~1.5 us of argument checking (scripts/bench.py), ~1 % of it.
    """
    soles = []
    for side in SIDES:
        fid = sole_frame_ids[side]
        joint = model.frames[fid].parentJoint
        soles += [
            data.oMf[fid].rotation,
            data.oMf[fid].translation,
            data.oMi[joint].rotation,
            data.v[joint].vector,
            data.a[joint].vector,
        ]
    arrays = PinocchioArrays(
        data.M, data.nle, data.J, data.oMi[1].rotation, data.oMi[1].translation, data.Ag,
        data.dAg, *soles,
    )  # fmt: skip
    for name, view in zip(arrays._fields, arrays, strict=True):
        # A copy would never see Pinocchio's updates: checked always (not an assert,
        # which python -O drops).
        if view.dtype != np.float64 or view.flags.owndata:
            raise RuntimeError(
                f"Pinocchio's {name} is not a float64 view into its Data (dtype "
                f"{view.dtype}, owndata {view.flags.owndata}): this Pinocchio is not supported"
            )
    return arrays


class Workspace:
    """Preallocated QP data for one stance and swing layout: one record
    (qp_kernels.workspace_layout) the kernels fill, and named views of its fields at the
    layout's shapes (qp_kernels.workspace_views).

    Unknowns ``x = [dv (nv,), f / FORCE_SCALE (12 k,)]``: forces enter in units of
    FORCE_SCALE so that their columns have the magnitude of the accelerations' (the
    problem is better conditioned).
    """

    def __init__(self, nv: int, n_feet: int, mu: float, h_force: float) -> None:
        n_corners = 4 * n_feet
        nf = 3 * n_corners
        n = nv + nf
        self.n, self.nv = n, nv
        #: (1,) record: what the kernels are passed.
        self.record = kern.new_workspace(nv, n_feet).array
        b = kern.workspace_views(self.record)
        self.Hd, self.gd, self.A, self.b, self.JcT = b.Hd, b.gd, b.A, b.b, b.JcT
        self.corners, self.cop_used = b.corners, b.cop_used
        self.x, self.y, self.z = b.x, b.y, b.z
        #: The outputs, overwritten by every solve on this workspace.
        self.solution = WbcSolution(tau=b.tau, dv=b.dv, cop=b.cop, forces=b.forces)
        self.dv = self.solution.dv
        #: LOCAL_WORLD_ALIGNED Jacobians (stance soles, swing sole, base joint) and the
        #: soles' classical accelerations the kernel gathered.
        self.jacobians = b.jacobians
        self.accelerations = b.accelerations
        #: The motor torque rows (qp_assembly.torque_rows), their range, multipliers.
        self.D, self.d_lo, self.d_hi, self.w = b.D, b.d_lo, b.d_hi, b.w
        #: Corner and torque-row states of the active set (qp_active_set), last tick's
        #: solution's.
        self.states = b.states
        self.tstates = b.tstates
        nj = nv - 6
        # quadprog's form: min 1/2 x^T G x - a^T x s.t. C^T x >= bq, the first 8 equal.
        # The pyramid rows P f_c <= 0 become -P f_c >= 0; their columns are constant.
        self.G = np.zeros((n, n))
        self.G[nv:, nv:] = h_force * np.eye(nf)
        self.C = np.zeros((n, 8 + 4 * n_corners + 2 * nj))
        self.bq = np.zeros(8 + 4 * n_corners + 2 * nj)
        rows = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu]])
        for c in range(n_corners):
            for r in range(4):
                self.C[nv + 3 * c : nv + 3 * c + 3, 8 + 4 * c + r] = -rows[r]


def quadprog_fallback(ws: Workspace, mu: float, h_force: float, stance: tuple[str, ...]) -> None:
    """The assembled QP by quadprog, into ``ws.x``; then the active-set iteration from
    the active set it found (the result then depends only on the QP, and the next tick
    starts from that set). Raises WbcError if neither quadprog nor the iteration from
    no active row solves it (the QP is always feasible, see the module docstring: that
    would be a numerical failure, reported as a solver failure of the run)."""
    nv = ws.nv
    G, C, bq = ws.G, ws.C, ws.bq
    G[:nv, :nv] = ws.Hd
    C[:, :8] = ws.A.T
    bq[:8] = ws.b
    # The torque rows as -D x >= -d_hi and D x >= d_lo; an unbounded side is the
    # trivially true 0 >= -1 (quadprog takes no infinite bounds).
    o = 8 + 4 * ws.states.shape[0]
    nj = ws.D.shape[0]
    hi, lo = np.isfinite(ws.d_hi), np.isfinite(ws.d_lo)
    np.negative(ws.D.T, out=C[:, o : o + nj])
    C[:, o : o + nj][:, ~hi] = 0.0
    bq[o : o + nj] = np.where(hi, -ws.d_hi, -1.0)
    C[:, o + nj :] = ws.D.T
    C[:, o + nj :][:, ~lo] = 0.0
    bq[o + nj :] = np.where(lo, ws.d_lo, -1.0)
    a = np.zeros(ws.n)
    np.negative(ws.gd, out=a[:nv])
    args = (ws.Hd, ws.gd, ws.A, ws.b, ws.D, ws.d_lo, ws.d_hi, ws.states, ws.tstates)
    out = (mu, h_force, ws.x, ws.y, ws.z, ws.w)
    try:
        x = quadprog.solve_qp(G.copy(), a, C.copy(), bq.copy(), 8)[0]
    except ValueError as exc:
        # quadprog reports degenerate problems (pyramid rows linearly dependent at an
        # unloaded corner) as inconsistent: the QP is feasible (f = 0 is), so iterate
        # again from no active row, with a larger bound on the steps.
        ws.states[:] = 0
        ws.tstates[:] = 0
        if kern.solve_from_states(*args, *out, 8 * kern.MAX_STEPS) >= 0:
            return
        raise WbcError(f"whole-body QP not solved ({exc}) with stance {stance}") from exc
    kern.learn_states(x, nv, mu, ws.states, ws.D, ws.d_lo, ws.d_hi, ws.tstates)
    if kern.solve_from_states(*args, *out, kern.MAX_STEPS) < 0:
        ws.x[:] = x
