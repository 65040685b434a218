"""Rerun recordings of a run: buffered per tick, sent as columns.

The loop (and a backend) asks a :class:`Recorder` for a *channel*, a preallocated
``(n_ticks, dim)`` array, and writes one row a tick; :meth:`Recorder.flush` sends
whatever rows are new with one ``send_columns`` call per channel (per body for
transforms), so a tick costs a few array stores instead of ~25 us a log call; channels
derived in blocks from rows kept elsewhere are filled first (:meth:`Recorder.add_filler`).
The file sink is opened up front and sent to about once a second of wall time (or every
``flush_every`` ticks, if asked; Rerun's writer thread writes it while the run goes on;
:meth:`Recorder.close` waits for all of it): an interrupted or failed run still leaves a
readable recording of everything up to its end, and a process killed outright one of
everything up to its last send. A send costs much the same whatever its rows (Rerun's
conversions, one per entity and column), so its pace is set in wall time: a send every
2000 ticks made the point mass's ticks ~4 us (12 %) dearer and a 6 s robot walk ~15 ms
longer.
The Rerun calls themselves are a writer's
(:class:`~biped_dcm.recording.writer.RrdWriter`), in this process by default or, with a
:class:`~biped_dcm.recording.writer_process.WriterProcess`, in a process of its own.
It writes a temporary file beside the ``.rrd`` and renames it at :meth:`Recorder.close`,
so a reader (or a second run writing the same path) never sees part of a file.

Channel kinds (``Recorder.channel(entity, dim, kind, ...)``), one row per tick:
    scalars     ``dim`` time series on ``entity`` (names, colours, widths per series;
                see :data:`PLOT_STYLES` for the defaults of the loop's plots)
    points3d    ``dim = 3 k``: k points; non-finite points are not drawn
    arrows3d    ``dim = 6 k``: k arrows (origin, vector); NaN or zero-length arrows
                are not drawn, so a push arrow shows only while the push acts
    strip3d     ``dim = 3 k``: a closed polygon of up to k vertices, NaN-padded
    transforms  ``dim = 7 n``: ``names`` = n body names; per body
                ``[x y z qw qx qy qz]`` (MuJoCo's w x y z quaternion), sent as
                ``Transform3D`` on ``entity/<name>``; NaN rows are skipped

The entity layout is in :mod:`biped_dcm.recording`.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from biped_dcm.recording.channels import KINDS, Channel, Series, nanoseconds
from biped_dcm.recording.null import NullRecorder  # noqa: F401  (importable from here too)
from biped_dcm.recording.styles import DRAW_STYLES, PLOT_STYLES, RGBA, series_colors


class Recorder:
    """Buffers a run's per-tick data and writes it to an ``.rrd`` file.

    Args:
        path: the ``.rrd`` file to write.
        n_ticks: upper bound on the number of ticks of the run.
        dt: tick length [s].
        flush_every: ticks between two sends to the file; default: a send after
            ``flush_seconds`` of wall time.
        flush_seconds: wall time [s] between two sends when ``flush_every`` is not given.
        writer: what sends to Rerun: an :class:`~biped_dcm.recording.writer.RrdWriter`
            (the default, in this process) or a
            :class:`~biped_dcm.recording.writer_process.WriterProcess` (Rerun in a process
            of its own; ``biped-dcm run`` uses one). The recorder itself never imports
            rerun.

    Raises:
        OSError: ``path`` cannot be written.
    """

    enabled = True

    def __init__(
        self,
        path: str | Path,
        n_ticks: int,
        dt: float,
        flush_every: int | None = None,
        flush_seconds: float = 1.0,
        writer=None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # The file being written: renamed to ``path`` at close (see the module docstring).
        self.partial_path = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
        self.n_ticks = int(n_ticks)
        self.dt = float(dt)
        self.flush_every = None if flush_every is None else int(flush_every)
        self.flush_seconds = float(flush_seconds)
        self._sent_at = time.perf_counter()
        self._times = nanoseconds(np.arange(self.n_ticks) * self.dt)
        self._channels: list[Channel] = []
        self._fillers: list[Callable[[int], None]] = []
        self._sent = 0
        self._closed = False
        self._events: list[tuple[float, str, str]] = []
        self._events_sent = 0
        self._footprints: np.ndarray | None = None
        self._pending_blueprint: tuple[bool, str | None] | None = None  # extra_3d, track
        self._pending_floors: list = []
        self._track: str | None = None
        try:
            # Here, not only in the writer: a writer in a process of its own reports a
            # failure only at the next call that waits for it.
            self.partial_path.touch()
        except OSError as exc:
            raise OSError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        if writer is None:
            from biped_dcm.recording.writer import RrdWriter  # imports rerun

            writer = RrdWriter()
        self._w = writer
        try:
            self._w.open(str(self.partial_path))
        except RuntimeError as exc:
            self.abort()
            raise OSError(f"cannot write {self.path}: {exc}") from None
        except BaseException:
            self.abort()
            raise

    # ------------------------------------------------------------------ channels
    def channel(
        self,
        entity: str,
        dim: int,
        kind: str = "scalars",
        names: Sequence[str] | None = None,
        every: int = 1,
        radius: float = 0.01,
        color: RGBA | None = None,
        colors: Sequence[RGBA] | None = None,
        widths: Sequence[float] | None = None,
        ground: float | None = None,
    ) -> np.ndarray:
        """A preallocated NaN buffer ``(n_ticks, dim)`` logged to ``entity``.

        Args:
            entity: entity path (for ``"transforms"``, the parent of the bodies).
            dim: row width (see the module docstring for each kind).
            kind: ``"scalars"``, ``"points3d"``, ``"arrows3d"``, ``"strip3d"`` or
                ``"transforms"``.
            names: series names (scalars) or body names (transforms, required).
            every: send only every ``every``-th row (3D drawings at 50-100 Hz); the
                writer must fill at least those rows.
            radius: point radius [m] (points3d).
            color: one colour for all points (points3d) or for a 1-dim scalars channel.
            colors: one colour per series (scalars); default from :data:`PLOT_STYLES`
                or :func:`series_colors`.
            widths: line width per series [ui points] (scalars).
            ground: draw the points / arrow origins at this height [m] instead of
                their own z (points3d, arrows3d); default from :data:`DRAW_STYLES`.

        Raises:
            ValueError: an unknown kind, or body names that do not match ``dim``.
        """
        if kind not in KINDS:
            raise ValueError(f"unknown channel kind {kind!r}; allowed: {', '.join(KINDS)}")
        data = np.full((self.n_ticks, dim), np.nan)
        ch = Channel(entity, kind, data, max(int(every), 1), radius, color)
        if kind in ("points3d", "arrows3d"):
            ch.ground = DRAW_STYLES.get(entity, {}).get("ground") if ground is None else ground
        if kind == "scalars":
            self._style_scalars(ch, dim, names, color, colors, widths)
        elif kind == "transforms":
            if names is None or 7 * len(names) != dim:
                raise ValueError(f"{entity}: a transforms channel needs dim = 7 * len(names)")
            ch.bodies = list(names)
        self._w.channel(len(self._channels), replace(ch, data=np.empty((0, dim))))
        self._channels.append(ch)
        return data

    def _style_scalars(self, ch, dim, names, color, colors, widths) -> None:
        """Series names, colours and widths; the caller's, else :data:`PLOT_STYLES`'."""
        style = {} if colors is not None else PLOT_STYLES.get(ch.entity, {})
        if "groups" in style:
            for sub, order in style["groups"].items():
                entity = f"{ch.entity}/{sub}"
                ch.series.append(Series(entity, np.array(order)))
                self._log_series_style(entity, style["names"], style["colors"], style["widths"])
            return
        ch.series = [Series(ch.entity, np.arange(dim))]
        if colors is None:
            colors = style.get("colors")
        if colors is None and color is not None and dim == 1:
            colors = [color]
        if colors is None:
            # Joints and feet by name; a lone series by its entity (plots/contact/left_fz).
            leaf = ch.entity.rsplit("/", 1)[-1]
            labels = list(names) if names else ([leaf] if dim == 1 else [])
            colors = series_colors(labels) if labels else None
        widths = widths if widths is not None else style.get("widths")
        self._log_series_style(ch.entity, names, colors, widths)

    def _log_series_style(self, entity, names, colors, widths) -> None:
        style = {}
        if names:
            style["names"] = list(names)
        if colors:
            style["colors"] = [tuple(c) for c in colors]
        if widths:
            style["widths"] = list(widths)
        if style:
            self._w.series_style(entity, style)

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        """A text event (step switch, push, fall) at time ``t`` [s]."""
        self._events.append((float(t), text, level))

    # ------------------------------------------------------------------ static
    def log_static_scenario(self, resolved: dict, source: str) -> None:
        """Store the resolved scenario and its source text in the recording."""
        body = (
            "# Resolved scenario\n\n```json\n"
            + json.dumps(resolved, indent=2)
            + "\n```\n\n# Source\n\n```toml\n"
            + source
            + "\n```\n"
        )
        self._w.document("scenario", body)

    def log_static_footprints(self, centers: np.ndarray, length: float, width: float) -> None:
        """Footprints ``(n, 2)`` [m] as flat boxes on the floor, numbered.

        Also frames the standard layout's top view and sizes the floor to them.
        """
        centers = np.asarray(centers, dtype=float)
        self._w.footprints(centers, float(length), float(width))
        half = np.array([length / 2, width / 2])
        pts = np.vstack([centers - half, centers + half])
        self._footprints = pts if self._footprints is None else np.vstack([self._footprints, pts])
        self._send_deferred()

    def log_static_path(self, entity: str, points: np.ndarray, color, z: float = 0.002) -> None:
        """A static ground-level polyline ``(n, 2)`` or ``(n, 3)`` [m]."""
        pts = np.asarray(points, dtype=float)
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.full(len(pts), z)])
        self._w.polyline(entity, pts, color)

    def log_static(self, entity: str, archetype) -> None:
        """Any other static Rerun archetype (the caller builds it, with rerun; with a
        writer in its own process it must pickle)."""
        self._w.static(entity, archetype)

    def log_robot(self, geoms: Sequence, root: str = "world/robot") -> None:
        """Log the robot's shapes once, each in its body frame.

        Args:
            geoms: :class:`biped_dcm.backends.mujoco_view.GeomSpec` (any object with
                ``body, name, type, size, pos, quat (w x y z), rgba`` works). A geom of
                body ``b`` goes to ``<root>/<b>/<name>``; its body moves with a
                ``"transforms"`` channel on ``root``. Planes become a flat grey box
                ``world/floor`` whose top is at the plane (``z = 0``), sized to the
                footprints when the plane is infinite (MuJoCo size 0).
            root: the entity the bodies hang under.
        """
        for g in geoms:
            if self._track is None and g.type != "plane" and g.body != "world":
                # The 3D view follows the first geom of the first moving body (the trunk):
                # the viewer tracks an entity by its bounds, a bare transform will not do.
                self._track = f"{root}/{g.body}/{g.name}"
            if g.type == "plane":
                self._pending_floors.append(g)
                continue
            self._w.geom(f"{root}/{g.body}/{g.name}", g)
        self._send_deferred()

    def send_blueprint(self, blueprint) -> None:
        """Send the layout the recording opens in (a ``rerun.blueprint.Blueprint``; with a
        writer in its own process it must pickle).

        A :func:`standard_blueprint` made without footprints waits for
        :meth:`log_static_footprints` (or the first flush) so its top view can frame them.
        """
        from biped_dcm.recording.layout import StandardBlueprint  # the caller had rerun

        if isinstance(blueprint, StandardBlueprint) and blueprint.footprints is None:
            self.use_standard_layout(blueprint.extra_3d, blueprint.track)
        else:
            self._pending_blueprint = None
            self._w.blueprint(blueprint)

    def use_standard_layout(self, extra_3d: bool = False, track: str | None = None) -> None:
        """Open the recording in :func:`standard_blueprint`'s layout (``extra_3d``,
        ``track`` as there), framed on the footprints once :meth:`log_static_footprints`
        (or the first flush) has them; without importing rerun here."""
        self._pending_blueprint = (bool(extra_3d), track)
        self._send_deferred()

    def _send_deferred(self, force: bool = False) -> None:
        """Send what waited for the footprints, once they are known (or ``force``)."""
        if self._footprints is None and not force:
            return
        if self._pending_blueprint is not None:
            extra_3d, track = self._pending_blueprint
            self._pending_blueprint = None
            self._w.standard_blueprint(extra_3d, self._footprints, track or self._track)
        for g in self._pending_floors:
            self._w.floor(g, self._footprints)
        self._pending_floors = []

    def add_filler(self, fill: Callable[[int], None]) -> None:
        """Have ``fill(upto)`` called before each send of the rows up to ``upto``: for
        channels derived, in blocks, from per-tick rows kept elsewhere (it must fill at
        least the rows it has been given so far, below ``upto``)."""
        self._fillers.append(fill)

    # ------------------------------------------------------------------ writing
    @property
    def rows_sent(self) -> int:
        """Ticks sent to the file so far (rows ``[0, rows_sent)`` of every channel)."""
        return self._sent

    def flush(self, upto: int, wait: bool = True) -> None:
        """Send rows ``[sent, upto)`` of every channel and the new events; ``wait`` for
        them to be written to the file (else Rerun's writer thread writes them while the
        run goes on).

        Raises:
            OSError: the file could not be written (e.g. the disk is full).
        """
        try:
            self._flush(upto, wait)
        except RuntimeError as exc:  # Rerun's file writer stopped: it could not write (or
            # the writer's process ended)
            raise OSError(f"cannot write {self.path} (is the disk full?): {exc}") from None

    def _flush(self, upto: int, wait: bool) -> None:
        self._send_deferred(force=True)
        upto = min(int(upto), self.n_ticks)
        for fill in self._fillers:
            fill(upto)
        lo = self._sent
        if upto > lo:
            for index, ch in enumerate(self._channels):
                start = lo + (-lo) % ch.every
                idx = np.arange(start, upto, ch.every)
                if len(idx) == 0:
                    continue
                self._w.rows(index, ch.data[idx], self._times[idx])
            self._sent = upto
        self._sent_at = time.perf_counter()
        if len(self._events) > self._events_sent:
            new = self._events[self._events_sent :]
            times = nanoseconds([e[0] for e in new])
            self._w.events(times, [e[1] for e in new], [e[2] for e in new])
            self._events_sent = len(self._events)
        self._w.flush(wait)

    def maybe_flush(self, tick: int) -> None:
        """Send rows up to ``tick`` when ``flush_every`` ticks have accumulated, or
        (by default) ``flush_seconds`` have passed since the last send (call it as often
        as every tick; the loop does every 100)."""
        if self.flush_every is not None:
            due = tick - self._sent >= self.flush_every
        else:
            due = tick > self._sent and time.perf_counter() - self._sent_at >= self.flush_seconds
        if due:
            self.flush(tick, wait=False)

    def close(self, upto: int) -> None:
        """Send what is left, finish the file and move it to :attr:`path` (idempotent).

        Raises:
            OSError: the file could not be finished (e.g. the disk is full); nothing is
                left at :attr:`path` from this run.
        """
        if self._closed:
            return
        try:
            self.flush(upto)
        except BaseException:
            self.abort()
            raise
        self._closed = True
        try:
            self._w.disconnect()
        except RuntimeError as exc:
            self._discard()
            raise OSError(f"cannot write {self.path}: {exc}") from None
        written = self.partial_path.stat().st_size if self.partial_path.exists() else 0
        if written == 0:
            self._discard()
            raise OSError(f"nothing was written to {self.partial_path} (is the disk full?)")
        os.replace(self.partial_path, self.path)

    def abort(self) -> None:
        """Stop recording and delete the unfinished file (a run that could not be done)."""
        self._closed = True
        try:
            self._w.disconnect()
        except RuntimeError:
            pass  # the writer had already failed; the file goes anyway
        finally:
            self._discard()

    def _discard(self) -> None:
        try:
            self.partial_path.unlink()
        except FileNotFoundError:
            pass
