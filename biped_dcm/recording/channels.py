"""Channels: a run's per-tick buffers, and the Rerun columns their rows are sent as.

A :class:`Channel` is one ``(n_ticks, dim)`` array of one kind (see
:mod:`biped_dcm.recording.recorder`); :func:`channel_columns` turns a range of its rows
into ``send_columns`` arguments on the :data:`TIMELINE`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from biped_dcm.recording.geoms import quat_wxyz_to_xyzw
from biped_dcm.recording.styles import COLORS, RGBA

#: The timeline every per-tick row and event is logged on.
TIMELINE = "sim_time"

#: The channel kinds :meth:`~biped_dcm.recording.Recorder.channel` accepts.
KINDS = ("scalars", "points3d", "arrows3d", "strip3d", "transforms")


def nanoseconds(t_seconds) -> np.ndarray:
    """Times [s] as whole nanoseconds: Rerun truncates float seconds, so tick 1025 at
    1 ms would land on 1.024999999 s, off the grid the events use."""
    return np.round(np.asarray(t_seconds, dtype=float) * 1e9).astype("timedelta64[ns]")


@dataclass
class Series:
    """One plotted entity of a scalars channel: the columns it draws."""

    entity: str
    columns: np.ndarray  # column indices into the channel, in drawing order


@dataclass
class Channel:
    """A per-tick buffer ``data`` ``(n_ticks, dim)`` and how its rows are drawn."""

    entity: str
    kind: str  # "scalars" | "points3d" | "arrows3d" | "strip3d" | "transforms"
    data: np.ndarray
    every: int
    radius: float
    color: RGBA | None
    series: list[Series] = field(default_factory=list)  # scalars
    bodies: list[str] = field(default_factory=list)  # transforms
    ground: float | None = None  # points3d / arrows3d: drawn at this height [m]


def channel_columns(ch: Channel, idx: np.ndarray, times: np.ndarray):
    """``(entity, times, columns)`` to send for rows ``idx`` of a channel."""
    rows = ch.data[idx]
    n = len(rows)
    if ch.kind == "scalars":
        for s in ch.series:
            vals = rows[:, s.columns]
            yield (
                s.entity,
                times,
                rr.Scalars.columns(scalars=vals if vals.shape[1] > 1 else vals[:, 0]),
            )
        return
    if ch.kind == "transforms":
        poses = rows.reshape(n, len(ch.bodies), 7)
        for b, name in enumerate(ch.bodies):
            p = poses[:, b]
            ok = np.all(np.isfinite(p), axis=1)
            if not ok.any():
                continue
            yield (
                f"{ch.entity}/{name}",
                times[ok],
                rr.Transform3D.columns(
                    translation=p[ok, :3], quaternion=quat_wxyz_to_xyzw(p[ok, 3:])
                ),
            )
        return
    if ch.kind == "points3d":
        pts = rows.reshape(n, -1, 3)
        if ch.ground is not None:
            pts = pts.copy()
            pts[:, :, 2] = ch.ground
        keep = np.all(np.isfinite(pts), axis=2)
        cols = {"positions": pts[keep], "radii": np.full(int(keep.sum()), ch.radius)}
        if ch.color is not None:
            cols["colors"] = np.tile(np.array(ch.color, dtype=np.uint8), (len(cols["radii"]), 1))
        yield ch.entity, times, rr.Points3D.columns(**cols).partition(keep.sum(axis=1))
        return
    if ch.kind == "arrows3d":
        arrows = rows.reshape(n, -1, 6)
        if ch.ground is not None:
            arrows = arrows.copy()
            arrows[:, :, 2] = ch.ground
        # "No arrow" rows (NaN or zero vector) get an empty batch: nothing is drawn then.
        keep = np.all(np.isfinite(arrows), axis=2) & np.any(arrows[:, :, 3:] != 0.0, axis=2)
        kept = arrows[keep]
        color = np.array(ch.color or COLORS["push"], dtype=np.uint8)
        cols = rr.Arrows3D.columns(
            origins=kept[:, :3],
            vectors=kept[:, 3:],
            colors=np.tile(color, (len(kept), 1)),
            radii=np.full(len(kept), 0.006),
        )
        yield ch.entity, times, cols.partition(keep.sum(axis=1))
        return
    if ch.kind == "strip3d":
        # A closed polygon of up to k vertices, NaN-padded: rows (n, 3k). Only the rows
        # that differ from the one before are sent (the viewer shows the latest row at
        # the time cursor, so repeating an unchanged polygon draws nothing new).
        same = np.all((rows[1:] == rows[:-1]) | (np.isnan(rows[1:]) & np.isnan(rows[:-1])), axis=1)
        send = np.concatenate(([True], ~same))
        rows, times, n = rows[send], times[send], int(send.sum())
        pts = rows.reshape(n, -1, 3)
        strips = []
        for poly in pts:
            poly = poly[~np.isnan(poly[:, 0])]
            strips.append(np.vstack([poly, poly[:1]]) if len(poly) else np.zeros((0, 3)))
        cols = rr.LineStrips3D.columns(
            strips=strips,
            colors=np.tile(np.array(ch.color or COLORS["support"], dtype=np.uint8), (n, 1)),
            radii=np.full(n, 0.003),
        )
        yield ch.entity, times, cols.partition([1] * n)
        return
    raise ValueError(f"unknown channel kind {ch.kind!r}")
