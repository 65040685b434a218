"""What the MuJoCo robot puts in a recording: its geoms, its body poses, its per-tick rows.

Pure MuJoCo and numpy (no rerun): :func:`robot_geometry` reads the static shapes once,
:class:`BodyPoseSampler` copies the moving bodies' world poses into a recorder
channel row each time the robot is drawn, and :class:`RobotChannels` registers the
robot's channels (poses, joint angles and torques, sole loads, COM, and the estimate
against the truth, :class:`~biped_dcm.backends.mujoco_estimate_view.EstimateView`) and
fills their rows every tick. :meth:`biped_dcm.recording.Recorder.log_robot` turns the
shapes into Rerun archetypes.

Quaternions here are MuJoCo's, **w x y z** (the project's public convention);
the recorder converts them to Rerun's x y z w.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from biped_dcm.backends.mujoco_estimate_view import EstimateView

__all__ = [
    "DRAW_EVERY",
    "GEOM_TYPES",
    "POSE_DIM",
    "BodyPoseSampler",
    "GeomSpec",
    "RobotChannels",
    "robot_geometry",
]

DRAW_EVERY = 10  # ticks between two robot poses in the recording (100 Hz)

#: The MuJoCo geom types that are drawn, by the name :class:`GeomSpec` uses.
GEOM_TYPES: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}

#: Numbers per body in a pose row: position x y z [m], then quaternion w x y z.
POSE_DIM = 7

#: The geom group that holds the robot's visual geoms (Menagerie convention).
VISUAL_GROUP = 2


@dataclass(frozen=True, eq=False)
class GeomSpec:
    """One drawable geom, in the frame of the body that carries it.

    Attributes:
        body: name of the body (``"world"`` for the floor).
        name: the geom's name, or ``<type><k>`` (its rank among the body's drawn geoms)
            when it has none; unique within ``body``.
        type: ``"box"``, ``"capsule"``, ``"cylinder"``, ``"sphere"``, ``"ellipsoid"``
            or ``"plane"``.
        size: ``(3,)`` MuJoCo's ``geom_size`` [m]: half sizes (box, ellipsoid), radius and
            half length of the cylindrical part (capsule, cylinder, along the geom's z),
            radius (sphere), half sizes in x and y, 0 meaning infinite (plane).
        pos: ``(3,)`` [m] geom centre in the body frame.
        quat: ``(4,)`` geom orientation in the body frame, **w x y z**.
        rgba: ``(4,)`` colour in [0, 1] (the material's, if the geom has one).
        collision: whether the geom makes or receives contacts (soles, floor).
    """

    body: str
    name: str
    type: str
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    rgba: np.ndarray
    collision: bool


def robot_geometry(model: mujoco.MjModel) -> list[GeomSpec]:
    """Every geom worth drawing: visual geoms (group 2) and collision geoms (soles, floor).

    Geoms of other groups that collide with nothing (none in ``biped.xml``) and geom
    types without a primitive (mesh, height field, SDF) are left out.

    Returns:
        The geoms in model order.
    """
    specs: list[GeomSpec] = []
    rank: dict[tuple[int, str], int] = {}
    for g in range(model.ngeom):
        kind = GEOM_TYPES.get(int(model.geom_type[g]))
        collision = bool(model.geom_contype[g] or model.geom_conaffinity[g])
        if kind is None or not (model.geom_group[g] == VISUAL_GROUP or collision):
            continue
        body_id = int(model.geom_bodyid[g])
        name = model.geom(g).name
        if not name:
            k = rank.get((body_id, kind), 0)
            rank[(body_id, kind)] = k + 1
            name = f"{kind}{k}"
        mat = int(model.geom_matid[g])
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        specs.append(
            GeomSpec(
                body=model.body(body_id).name,
                name=name,
                type=kind,
                size=model.geom_size[g].copy(),
                pos=model.geom_pos[g].copy(),
                quat=model.geom_quat[g].copy(),
                rgba=np.array(rgba, dtype=float),
                collision=collision,
            )
        )
    return specs


class BodyPoseSampler:
    """Copies the world poses of the bodies that carry drawn geoms.

    Args:
        model: the MuJoCo model; the bodies are those of :func:`robot_geometry`
            except the world body, in body-id order.

    Attributes:
        body_ids: ``(n_bodies,)`` MuJoCo body ids.
        body_names: their names (the entity names the recorder draws them under).
        dim: ``n_bodies * 7``, the width of a pose row.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        names = {s.body for s in robot_geometry(model)} - {model.body(0).name}
        ids = sorted(model.body(n).id for n in names)
        self.body_ids = np.array(ids, dtype=int)
        self.body_names: tuple[str, ...] = tuple(model.body(i).name for i in ids)
        self.dim = POSE_DIM * len(ids)

    def sample(self, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """Write the poses at ``data`` (after ``mj_kinematics`` / ``mj_step``) into ``out``.

        Args:
            data: the MuJoCo data; ``xpos`` and ``xquat`` are read.
            out: ``(n_bodies * 7,)`` or ``(n_bodies, 7)`` preallocated float row, e.g. one
                row of a recorder ``"transforms"`` channel; per body
                ``[x y z qw qx qy qz]``, position [m] and quaternion (w x y z) in world.

        Returns:
            ``out`` viewed as ``(n_bodies, 7)``.

        Raises:
            ValueError: ``out`` has the wrong size or is not contiguous (it would be copied).
        """
        if out.size != self.dim:
            raise ValueError(f"out holds {out.size} numbers, {self.dim} expected")
        poses = out.reshape(len(self.body_ids), POSE_DIM)
        if not np.may_share_memory(poses, out):
            raise ValueError("out must be a contiguous float row (a channel row is)")
        poses[:, :3] = data.xpos[self.body_ids]
        poses[:, 3:] = data.xquat[self.body_ids]
        return poses


class RobotChannels:
    """The robot's channels in a recording, registered once, filled every tick.

    Args:
        recorder: the :class:`~biped_dcm.recording.Recorder` (or ``NullRecorder``).
        model: the MuJoCo model of the run.
        robot: the robot's maps (:class:`~biped_dcm.robot.model.RobotModel`).
        omega: the LIP's natural frequency [1/s] (the estimate view's DCM).
        pelvis: the pelvis body id (its subtree COM is the whole-body COM).

    Attributes:
        estimate: the estimate-against-truth view, its errors derived at the end.
    """

    def __init__(self, recorder, model: mujoco.MjModel, robot, omega: float, pelvis: int):
        recorder.log_robot(robot_geometry(model))
        self._sampler = BodyPoseSampler(model)
        self._poses = recorder.channel(
            "world/robot", self._sampler.dim, "transforms", names=self._sampler.body_names,
            every=DRAW_EVERY,
        )  # fmt: skip
        names = list(robot.joint_names)
        self._q = recorder.channel("plots/joints/angle", 12, names=names)
        adr = robot.mj_qpos_adr
        contiguous = np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr)))
        self._qpos_joints = slice(adr[0], adr[0] + len(adr)) if contiguous else adr
        self._tau = recorder.channel("plots/joints/torque", 12, names=names)
        self._fz = recorder.channel("plots/contact", 2, names=["left fz", "right fz"])
        self._com = recorder.channel("plots/com", 3, names=["x", "y", "z"])
        self._pelvis = pelvis
        self.estimate = EstimateView(recorder, model, len(self._q), omega)

    def record(
        self, tick: int, data: mujoco.MjData, foot_fz: np.ndarray, estimate, truth,
        true_quat: np.ndarray, sensed_contact, reading: np.ndarray,
    ) -> None:  # fmt: skip
        """Row ``tick``: MuJoCo's state after the tick's ``mj_step1`` (the pose every
        :data:`DRAW_EVERY` ticks), the soles' loads ``foot_fz`` (2,) [N], and the
        estimate against the truth (``truth`` the backend's, its base quaternion
        ``true_quat``; the estimator's sensed contacts and sensor frame)."""
        d = data
        if tick % DRAW_EVERY == 0:
            self._sampler.sample(d, self._poses[tick])
        self._q[tick] = d.qpos[self._qpos_joints]
        self._tau[tick] = d.actuator_force
        self._fz[tick] = foot_fz
        self._com[tick] = d.subtree_com[self._pelvis]
        self.estimate.store(tick, estimate, truth, true_quat, sensed_contact, reading, foot_fz)
