"""What a recording sends to Rerun: :class:`RrdWriter`, the recorder's one use of rerun.

The :class:`~biped_dcm.recording.Recorder` keeps a run's buffers and decides what to
send when; the writer turns plain data (arrays, strings, geom descriptions, channel
descriptions) into Rerun archetypes and columns and sends them to an ``.rrd`` file. Its
methods take nothing that needs rerun to build, so the same calls can be made here or,
pickled, in a process of their own (:mod:`biped_dcm.recording.writer_process`).

Rerun's own errors (its file writer stopped: a full disk, say) come out as
``RuntimeError``; the recorder reports them as ``OSError`` naming the file.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from biped_dcm.recording.channels import TIMELINE, Channel
from biped_dcm.recording.geoms import floor_archetype, geom_archetype, quat_wxyz_to_xyzw
from biped_dcm.recording.layout import standard_blueprint
from biped_dcm.recording.styles import COLORS

__all__ = ["RrdWriter", "channel_columns"]


class RrdWriter:
    """Sends a recording's data to one ``.rrd`` file (:meth:`open` first).

    Every method but :meth:`open` and :meth:`disconnect` may be called in any order;
    each call's data is sent at once (Rerun's writer thread writes it to the file).
    """

    def __init__(self) -> None:
        self.rec: rr.RecordingStream | None = None
        self._channels: dict[int, Channel] = {}
        self._last_rows: dict[int, np.ndarray] = {}  # per strip3d channel, its last row

    def open(self, path: str) -> None:
        """Start the recording stream, saving to ``path``.

        Raises:
            RuntimeError: Rerun cannot write ``path``.
        """
        self.rec = rr.RecordingStream("biped_dcm", make_default=False)
        self._channels, self._last_rows = {}, {}
        self.rec.save(str(path))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # ------------------------------------------------------------------ static
    def series_style(self, entity: str, style: dict) -> None:
        """A time series' names, colours and widths (``SeriesLines`` keywords)."""
        self.rec.log(entity, rr.SeriesLines(**style), static=True)

    def document(self, entity: str, markdown: str) -> None:
        self.rec.log(entity, rr.TextDocument(markdown, media_type="text/markdown"), static=True)

    def footprints(self, centers: np.ndarray, length: float, width: float) -> None:
        """Footprints ``(n, 2)`` [m] as numbered flat boxes on the floor."""
        n = len(centers)
        self.rec.log(
            "world/footprints",
            rr.Boxes3D(
                centers=np.column_stack([centers, np.full(n, 0.001)]),
                half_sizes=[[length / 2, width / 2, 0.001]] * n,
                labels=[str(i) for i in range(n)],
                colors=[COLORS["footprint"]],
                fill_mode=rr.components.FillMode.Solid,
            ),
            static=True,
        )

    def polyline(self, entity: str, points: np.ndarray, color) -> None:
        """A static polyline ``(n, 3)`` [m]."""
        self.rec.log(entity, rr.LineStrips3D([points], colors=[color], radii=[0.003]), static=True)

    def static(self, entity: str, archetype) -> None:
        """Any static archetype (built by the caller, with rerun)."""
        self.rec.log(entity, archetype, static=True)

    def geom(self, entity: str, geom) -> None:
        """One robot geom (a :class:`~biped_dcm.backends.mujoco_view.GeomSpec`)."""
        self.rec.log(entity, geom_archetype(geom), static=True)

    def floor(self, geom, footprints: np.ndarray | None) -> None:
        """The floor plane as a flat box, sized to ``footprints`` if it is infinite."""
        self.rec.log("world/floor", floor_archetype(geom, footprints), static=True)

    def blueprint(self, blueprint) -> None:
        """Any Rerun blueprint (built by the caller)."""
        self.rec.send_blueprint(blueprint)

    def standard_blueprint(
        self, extra_3d: bool, footprints: np.ndarray | None, track: str | None
    ) -> None:
        """The layout a run opens in (:func:`~biped_dcm.recording.standard_blueprint`)."""
        self.rec.send_blueprint(standard_blueprint(extra_3d, footprints, track))

    # ------------------------------------------------------------------ per tick
    def channel(self, index: int, channel: Channel) -> None:
        """Describe channel ``index`` (its ``data`` is not used: rows come in :meth:`rows`)."""
        self._channels[index] = channel

    def rows(self, index: int, rows: np.ndarray, times: np.ndarray) -> None:
        """Send ``rows`` of channel ``index`` at ``times`` (whole nanoseconds)."""
        ch = self._channels[index]
        before = self._last_rows.get(index)
        for entity, at, columns in channel_columns(ch, rows, times, before):
            self.rec.send_columns(
                entity, indexes=[rr.TimeColumn(TIMELINE, duration=at)], columns=columns
            )
        if ch.kind == "strip3d" and len(rows):
            self._last_rows[index] = rows[-1].copy()

    def events(self, times: np.ndarray, texts: Sequence[str], levels: Sequence[str]) -> None:
        """Text events at ``times`` (whole nanoseconds)."""
        self.rec.send_columns(
            "events",
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.TextLog.columns(text=list(texts), level=list(levels)),
        )

    # ------------------------------------------------------------------ file
    def flush(self, wait: bool) -> None:
        """Hand everything sent to the file writer; ``wait`` until it is written."""
        self.rec.flush(timeout_sec=1e38 if wait else 0.0)

    def disconnect(self) -> None:
        """Write everything and close the file (idempotent)."""
        if self.rec is not None:
            rec, self.rec = self.rec, None
            rec.disconnect()


def channel_columns(
    ch: Channel, rows: np.ndarray, times: np.ndarray, before: np.ndarray | None = None
):
    """``(entity, times, columns)`` to send for ``rows`` of a channel, at ``times``
    (``before``: the channel's last row sent, if any; a strip3d channel sends only the
    rows that change)."""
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
        # the time cursor, so repeating an unchanged polygon draws nothing new), the one
        # before the first being the last row of the previous send (``before``): so what
        # is sent does not depend on where the sends cut the run.
        prev = np.full_like(rows, np.inf)  # the row before each: none (inf) for the first
        prev[1:] = rows[:-1]
        if before is not None:
            prev[0] = before
        same = np.all((rows == prev) | (np.isnan(rows) & np.isnan(prev)), axis=1)
        rows, times, n = rows[~same], times[~same], int((~same).sum())
        if n == 0:
            return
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
