"""MuJoCo geoms as Rerun archetypes, and MuJoCo's quaternions in Rerun's order.

The one place of the w x y z (MuJoCo) -> x y z w (Rerun) conversion: static robot
shapes here, body poses in :mod:`biped_dcm.recording.writer`.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from biped_dcm.recording.styles import COLORS, RGBA

_SOLID = rr.components.FillMode.Solid


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions ``(..., 4)`` w x y z -> Rerun's x y z w (a copy)."""
    q = np.asarray(q, dtype=float)
    return q[..., [1, 2, 3, 0]]


def _rotate(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` (3,) rotated by the unit quaternion ``q_wxyz``."""
    w, u = q_wxyz[0], np.asarray(q_wxyz[1:])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _rgba8(rgba) -> RGBA:
    return tuple(int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba)


def geom_archetype(g):
    """The Rerun archetype of one MuJoCo geom, in its body frame."""
    size, pos, q = np.asarray(g.size, float), np.asarray(g.pos, float), np.asarray(g.quat, float)
    pose = {"quaternions": [rr.Quaternion(xyzw=quat_wxyz_to_xyzw(q))], "colors": [_rgba8(g.rgba)]}
    if g.type == "box":
        return rr.Boxes3D(half_sizes=[size], centers=[pos], fill_mode=_SOLID, **pose)
    if g.type == "capsule":
        # Rerun's capsule runs from its origin along +z; MuJoCo's is centred on the geom.
        start = pos - _rotate(q, np.array([0.0, 0.0, size[1]]))
        return rr.Capsules3D(
            lengths=[2 * size[1]], radii=[size[0]], translations=[start], fill_mode=_SOLID, **pose
        )
    if g.type == "cylinder":
        return rr.Cylinders3D(
            lengths=[2 * size[1]], radii=[size[0]], centers=[pos], fill_mode=_SOLID, **pose
        )
    if g.type in ("sphere", "ellipsoid"):
        half = [size[0]] * 3 if g.type == "sphere" else size
        return rr.Ellipsoids3D(half_sizes=[half], centers=[pos], fill_mode=_SOLID, **pose)
    raise ValueError(f"geom {g.body}/{g.name}: cannot draw type {g.type!r}")


def floor_archetype(g, footprints: np.ndarray | None):
    """A plane as a thin box whose top face is the plane; infinite planes cover the walk."""
    half = np.asarray(g.size[:2], float)
    center = np.asarray(g.pos[:2], float)
    if np.any(half <= 0):
        lo, hi = (-1.0, -1.0), (2.0, 1.0)
        if footprints is not None:
            lo, hi = footprints.min(axis=0) - 1.0, footprints.max(axis=0) + 1.0
        center = (np.asarray(lo) + np.asarray(hi)) / 2
        half = (np.asarray(hi) - np.asarray(lo)) / 2
    thick = 0.005
    return rr.Boxes3D(
        half_sizes=[[half[0], half[1], thick]],
        centers=[[center[0], center[1], g.pos[2] - thick - 0.0005]],
        colors=[COLORS["floor"]],
        fill_mode=_SOLID,
    )
