"""Rerun recordings of a run: buffered per tick, sent as columns.

The only module that imports rerun. The loop (and a backend) asks for a
*channel*, a preallocated ``(n_ticks, dim)`` array, and writes one row a tick;
:meth:`Recorder.flush` sends whatever rows are new with one ``send_columns`` call
per channel, so a tick costs a few array stores instead of ~25 us a log call.
The file sink is opened up front and flushed regularly: an interrupted or failed
run still leaves a readable recording of everything up to its end.

Entity layout (``world`` is z up, x forward, metres):
    world/footprints         planned footprints (static boxes)
    world/dcm/planned_path   the planned DCM trajectory (static line)
    world/dcm/planned        planned DCM now            (moving point)
    world/dcm/measured       measured DCM now
    world/com                measured COM
    world/zmp/command        commanded ZMP
    world/cop                measured centre of pressure
    world/support            current support polygon
    plots/...                time series (see :data:`PLOTS`)
    events                   step switches, pushes, falls (text log)
    scenario                 the resolved scenario (static text document)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

TIMELINE = "sim_time"

#: Colours (RGBA) used consistently across views.
COLORS = {
    "planned": (120, 120, 120, 255),
    "measured": (230, 80, 30, 255),
    "zmp": (30, 120, 230, 255),
    "cop": (40, 170, 60, 255),
    "com": (160, 60, 200, 255),
    "push": (220, 20, 60, 255),
    "footprint": (90, 90, 90, 255),
    "support": (40, 170, 60, 255),
}


@dataclass
class _Channel:
    entity: str
    kind: str  # "scalars" | "points3d" | "arrows3d" | "strip3d"
    data: np.ndarray
    every: int
    radius: float
    color: tuple[int, int, int, int] | None


class Recorder:
    """Buffers a run's per-tick data and writes it to an ``.rrd`` file.

    Args:
        path: the ``.rrd`` file to write.
        n_ticks: upper bound on the number of ticks of the run.
        dt: tick length [s].
        flush_every: ticks between two sends to the file.
    """

    enabled = True

    def __init__(self, path: str | Path, n_ticks: int, dt: float, flush_every: int = 2000) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.n_ticks = int(n_ticks)
        self.dt = float(dt)
        self.flush_every = int(flush_every)
        self._times = np.arange(self.n_ticks) * self.dt
        self._channels: list[_Channel] = []
        self._sent = 0
        self._closed = False
        self._events: list[tuple[float, str, str]] = []
        self._events_sent = 0
        self.rec = rr.RecordingStream("biped_dcm", make_default=False)
        self.rec.save(str(self.path))

    # ------------------------------------------------------------------ channels
    def channel(
        self,
        entity: str,
        dim: int,
        kind: str = "scalars",
        names: list[str] | None = None,
        every: int = 1,
        radius: float = 0.01,
        color=None,
    ) -> np.ndarray:
        """A preallocated NaN buffer ``(n_ticks, dim)`` logged to ``entity``.

        ``every`` > 1 sends only every ``every``-th row (3D drawings at 50-100 Hz).
        """
        data = np.full((self.n_ticks, dim), np.nan)
        self._channels.append(_Channel(entity, kind, data, int(every), radius, color))
        if kind == "scalars":
            style = {"names": names} if names else {}
            if color is not None and dim == 1:
                style["colors"] = [color]
            if style:
                self.rec.log(entity, rr.SeriesLines(**style), static=True)
        return data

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
        self.rec.log("scenario", rr.TextDocument(body, media_type="text/markdown"), static=True)

    def log_static_footprints(self, centers: np.ndarray, length: float, width: float) -> None:
        """Footprints ``(n, 2)`` [m] as flat boxes on the floor, numbered."""
        centers = np.asarray(centers, dtype=float)
        n = len(centers)
        self.rec.log(
            "world/footprints",
            rr.Boxes3D(
                centers=np.column_stack([centers, np.full(n, 0.001)]),
                half_sizes=[[length / 2, width / 2, 0.001]] * n,
                labels=[str(i) for i in range(n)],
                colors=[COLORS["footprint"]],
            ),
            static=True,
        )

    def log_static_path(self, entity: str, points: np.ndarray, color, z: float = 0.002) -> None:
        """A static ground-level polyline ``(n, 2)`` or ``(n, 3)`` [m]."""
        pts = np.asarray(points, dtype=float)
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.full(len(pts), z)])
        self.rec.log(entity, rr.LineStrips3D([pts], colors=[color], radii=[0.003]), static=True)

    def log_static(self, entity: str, archetype) -> None:
        """Anything else static (robot meshes, the floor); archetypes built by callers
        in this module only."""
        self.rec.log(entity, archetype, static=True)

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        self.rec.send_blueprint(blueprint)

    # ------------------------------------------------------------------ writing
    def flush(self, upto: int) -> None:
        """Send rows ``[sent, upto)`` of every channel and the new events."""
        upto = min(int(upto), self.n_ticks)
        lo = self._sent
        if upto > lo:
            for ch in self._channels:
                start = lo + (-lo) % ch.every
                idx = np.arange(start, upto, ch.every)
                if len(idx) == 0:
                    continue
                times = rr.TimeColumn(TIMELINE, duration=self._times[idx])
                rows = ch.data[idx]
                self.rec.send_columns(ch.entity, indexes=[times], columns=_columns(ch, rows))
            self._sent = upto
        if len(self._events) > self._events_sent:
            new = self._events[self._events_sent :]
            self.rec.send_columns(
                "events",
                indexes=[rr.TimeColumn(TIMELINE, duration=[e[0] for e in new])],
                columns=rr.TextLog.columns(text=[e[1] for e in new], level=[e[2] for e in new]),
            )
            self._events_sent = len(self._events)
        self.rec.flush()

    def maybe_flush(self, tick: int) -> None:
        """Flush when ``flush_every`` ticks have accumulated (call once a tick)."""
        if tick - self._sent >= self.flush_every:
            self.flush(tick)

    def close(self, upto: int) -> None:
        """Send what is left and finish the file (idempotent)."""
        if self._closed:
            return
        self.flush(upto)
        self.rec.disconnect()
        self._closed = True


class NullRecorder:
    """Accepts everything, writes nothing (``--no-rrd``)."""

    enabled = False
    path = None

    def __init__(self, n_ticks: int, dt: float) -> None:
        self.n_ticks = n_ticks

    def channel(self, entity, dim, kind="scalars", names=None, every=1, radius=0.01, color=None):
        return np.full((self.n_ticks, dim), np.nan)

    def event(self, t, text, level="INFO"):
        pass

    def __getattr__(self, name):
        if name.startswith(("log_static", "send_blueprint", "flush", "maybe_flush", "close")):
            return lambda *a, **k: None
        raise AttributeError(name)


def _columns(ch: _Channel, rows: np.ndarray):
    n = len(rows)
    if ch.kind == "scalars":
        return rr.Scalars.columns(scalars=rows if rows.shape[1] > 1 else rows[:, 0])
    if ch.kind == "points3d":
        pts = rows.reshape(n, -1, 3)
        cols = {
            "positions": pts.reshape(-1, 3),
            "radii": np.full(pts.shape[0] * pts.shape[1], ch.radius),
        }
        if ch.color is not None:
            cols["colors"] = np.tile(np.array(ch.color, dtype=np.uint8), (len(cols["radii"]), 1))
        return rr.Points3D.columns(**cols).partition([pts.shape[1]] * n)
    if ch.kind == "arrows3d":
        arrows = rows.reshape(n, -1, 6)
        # NaN rows are "no arrow": zero-length vectors keep the partitioning simple.
        arrows = np.nan_to_num(arrows)
        return rr.Arrows3D.columns(
            origins=arrows[:, :, :3].reshape(-1, 3),
            vectors=arrows[:, :, 3:].reshape(-1, 3),
        ).partition([arrows.shape[1]] * n)
    if ch.kind == "strip3d":
        # A closed polygon of up to k vertices, NaN-padded: rows (n, 3k).
        pts = rows.reshape(n, -1, 3)
        strips = []
        for poly in pts:
            poly = poly[~np.isnan(poly[:, 0])]
            strips.append(np.vstack([poly, poly[:1]]) if len(poly) else np.zeros((0, 3)))
        return rr.LineStrips3D.columns(strips=strips).partition([1] * n)
    raise ValueError(f"unknown channel kind {ch.kind!r}")


def standard_blueprint(extra_3d: bool = False) -> rrb.Blueprint:
    """The layout a run opens in: a ground view, the DCM/ZMP plots, events."""
    ground = rrb.Spatial3DView(
        name="World" if extra_3d else "Top view",
        origin="world",
        eye_controls=rrb.EyeControls3D(
            position=[0.4, -2.2, 1.6] if extra_3d else [0.6, 0.15, 3.0],
            look_target=[0.6, 0.15, 0.3 if extra_3d else 0.0],
            eye_up=[0.0, 0.0, 1.0] if extra_3d else [1.0, 0.0, 0.0],
        ),
    )
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="DCM x", origin="plots/dcm_x"),
        rrb.TimeSeriesView(name="DCM y", origin="plots/dcm_y"),
        rrb.TimeSeriesView(name="ZMP command vs CoP", origin="plots/zmp"),
        rrb.TimeSeriesView(name="Push force", origin="plots/push"),
    )
    left = rrb.Vertical(
        ground,
        rrb.Tabs(
            rrb.TextLogView(name="Events", origin="events"),
            rrb.TextDocumentView(name="Scenario", origin="scenario"),
        ),
        row_shares=[3, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, plots, column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE, play_state="paused"),
        collapse_panels=True,
    )
