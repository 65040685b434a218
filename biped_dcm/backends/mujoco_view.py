"""What a recording needs to draw the MuJoCo robot: its geoms and its body poses.

Pure MuJoCo and numpy (no rerun): :func:`robot_geometry` reads the static shapes once,
:class:`BodyPoseSampler` copies the moving bodies' world poses into a recorder
channel row each time the robot is drawn. :meth:`biped_dcm.recording.Recorder.log_robot`
turns the shapes into Rerun archetypes.

Quaternions here are MuJoCo's, **w x y z** (the project's public convention);
the recorder converts them to Rerun's x y z w.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["GEOM_TYPES", "POSE_DIM", "BodyPoseSampler", "GeomSpec", "robot_geometry"]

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
