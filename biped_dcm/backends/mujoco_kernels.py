"""Every compiled kernel of a robot run, loaded up front (``biped-dcm check`` and sweeps
do it before their worker processes start, so that forked workers inherit them).

The kernels themselves, their ``njit`` and their on-disk cache: :mod:`biped_dcm.robot.jit`.
This lives with the backends, not there, because loading them means building the objects
that own them (the IK, the whole-body controller, the estimator, the contact reader and
the judge), several of which are the robot backend's.
"""

from __future__ import annotations

from biped_dcm.backends.mujoco_contacts import SoleContacts
from biped_dcm.backends.mujoco_judge import PhysicalJudge
from biped_dcm.robot.ik import WholeBodyIK
from biped_dcm.robot.model import load_mujoco, robot_model
from biped_dcm.robot.qp_kernels import warm_up_fallback
from biped_dcm.robot.wbc import WholeBodyController
from biped_dcm.sensing.estimator import KinematicInertialEstimator
from biped_dcm.sensing.settings import SensingSpec

__all__ = ["load_kernels"]


def load_kernels(fallback: bool = True) -> None:
    """Compile (or load from the cache) every kernel the loop calls, in this process.

    Building the IK, the whole-body controller, the state estimator, the soles' contact
    reader and the judge does it: each runs its kernels once in its constructor; the
    whole-body controller's fallback kernels, which a run loads only if it needs them,
    are loaded too unless ``fallback`` is false
    (:func:`biped_dcm.robot.qp_kernels.warm_up_fallback`).
    """
    robot = robot_model()
    sole_half = (0.5 * robot.sole_size[0], 0.5 * robot.sole_size[1])
    WholeBodyIK(robot)
    WholeBodyController(robot, sole_half)
    if fallback:
        warm_up_fallback(robot.pin_model.nv)
    model = load_mujoco()[0]
    KinematicInertialEstimator(robot, model, SensingSpec(), 0.001, 4.0)
    sides = robot.sole_frame_ids
    SoleContacts(model, {side: model.geom(f"{side}_sole_box").id for side in sides})
    PhysicalJudge(model, {side: model.site(f"{side}_sole").id for side in sides}, sole_half, 0.001)
