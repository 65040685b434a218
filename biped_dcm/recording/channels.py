"""Channels: a run's per-tick buffers (no rerun here).

A :class:`Channel` is one ``(n_ticks, dim)`` array of one kind (see
:mod:`biped_dcm.recording.recorder`);
:func:`biped_dcm.recording.writer.channel_columns` turns rows of it into Rerun columns
on the :data:`TIMELINE`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from biped_dcm.recording.styles import RGBA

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
