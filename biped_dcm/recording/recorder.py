"""Rerun recordings of a run: buffered per tick, sent as columns.

The only module that imports rerun. The loop (and a backend) asks for a
*channel*, a preallocated ``(n_ticks, dim)`` array, and writes one row a tick;
:meth:`Recorder.flush` sends whatever rows are new with one ``send_columns`` call
per channel (per body for transforms), so a tick costs a few array stores instead
of ~25 us a log call. The file sink is opened up front and flushed regularly: an
interrupted or failed run still leaves a readable recording of everything up to
its end.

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

Entity layout (``world`` is z up, x forward, metres):
    world/floor              the floor (static flat box, sized to the footprints)
    world/footprints         planned footprints (static boxes)
    world/dcm/planned_path   the planned DCM trajectory (static line)
    world/com/planned_path   the planned COM trajectory (static line)
    world/dcm/planned        planned DCM now            (moving point)
    world/dcm/measured       measured DCM now
    world/com                measured COM, drawn on the floor (see :data:`DRAW_STYLES`)
    world/zmp/command        commanded ZMP
    world/cop                measured centre of pressure
    world/support            current support polygon
    world/push               the push force at the COM (on the floor), 1 cm/N, while it acts
    world/robot/<body>           a body's world pose (Transform3D, "transforms" channel)
    world/robot/<body>/<geom>    its geoms, static, in the body frame (:meth:`log_robot`)
    plots/dcm_x, plots/dcm_y     planned vs measured DCM per axis
    plots/zmp/x, plots/zmp/y     planned vs commanded ZMP vs CoP per axis
    plots/push, plots/dcm_error  push force, |DCM error|
    plots/joints/angle|torque    12 series each, named after the joints (MuJoCo)
    plots/contact/...            vertical contact force per foot (MuJoCo)
    plots/com                    measured COM (MuJoCo)
    events                   step switches, pushes, falls (text log)
    scenario                 the resolved scenario (static text document)
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

TIMELINE = "sim_time"

RGBA = tuple[int, int, int, int]

#: Colours (RGBA) used consistently across views.
COLORS: dict[str, RGBA] = {
    "planned": (125, 125, 125, 255),
    "measured": (240, 110, 30, 255),
    "zmp": (40, 130, 240, 255),
    "cop": (60, 190, 80, 255),
    "com": (170, 80, 220, 255),
    "push": (230, 30, 70, 255),
    "push_y": (250, 170, 30, 255),
    "footprint": (185, 185, 190, 255),
    "support": (60, 190, 80, 255),
    "floor": (90, 95, 105, 255),
    "left": (40, 130, 240, 255),
    "right": (240, 90, 40, 255),
}

#: Default styles of the loop's (and the MuJoCo backend's) time series, by channel entity,
#: used when the caller gives no colours. ``groups`` splits a channel's columns into
#: sub-entities ``<entity>/<group>`` (one plot each); ``order`` lists the columns drawn
#: in a group, bottom to top, and ``names``, ``colors``, ``widths`` go with that order.
PLOT_STYLES: dict[str, dict] = {
    "plots/dcm_x": {
        "colors": [COLORS["planned"], COLORS["measured"]],
        "widths": [4.0, 1.5],
    },
    "plots/dcm_y": {
        "colors": [COLORS["planned"], COLORS["measured"]],
        "widths": [4.0, 1.5],
    },
    # columns: command x, command y, CoP x, CoP y, planned x, planned y
    "plots/zmp": {
        "groups": {"x": [4, 0, 2], "y": [5, 1, 3]},
        "names": ["planned", "command", "CoP"],
        "colors": [COLORS["planned"], COLORS["zmp"], COLORS["cop"]],
        "widths": [4.0, 2.5, 1.2],
    },
    "plots/push": {"colors": [COLORS["push"], COLORS["push_y"]]},
    "plots/dcm_error": {"colors": [COLORS["measured"]]},
}

_AXIS_COLORS: dict[str, RGBA] = {
    "x": (230, 70, 70, 255),
    "y": (70, 190, 90, 255),
    "z": (70, 130, 240, 255),
    "fx": (230, 70, 70, 255),
    "fy": (70, 190, 90, 255),
    "fz": (70, 130, 240, 255),
}

#: Default drawing of the loop's 3D channels. The COM and the push are drawn on the floor
#: with the DCM, ZMP and CoP: in the top view a point 0.57 m up is displaced by the
#: perspective (it looks outside its footprint), and on the robot it hides in the trunk.
#: Its height is in ``plots/com``.
DRAW_STYLES: dict[str, dict] = {
    "world/com": {"ground": 0.005},
    "world/push": {"ground": 0.01},
}

_JOINT_HUES = {
    "hip_yaw": 0.0,
    "hip_roll": 0.12,
    "hip_pitch": 0.3,
    "knee": 0.5,
    "ankle_pitch": 0.65,
    "ankle_roll": 0.8,
}


def series_colors(names: Sequence[str]) -> list[RGBA] | None:
    """Colours for series named after joints or feet, ``None`` when they are not.

    A joint (``left_knee``) gets a hue per joint kind, saturated on the left leg and
    pale on the right; any other name starting with ``left``/``right`` gets the side
    colour; axis names (``x``, ``y``, ``z``, ``fx``...) get red, green, blue.
    """
    if all(n in _AXIS_COLORS for n in names):
        return [_AXIS_COLORS[n] for n in names]
    out: list[RGBA] = []
    for name in names:
        side, _, rest = name.replace(" ", "_").partition("_")
        if side not in ("left", "right"):
            return None
        hue = _JOINT_HUES.get(rest)
        if hue is None:
            out.append(COLORS[side])
            continue
        sat, val = (0.85, 0.95) if side == "left" else (0.4, 1.0)
        out.append(_hsv(hue, sat, val))
    return out


def _hsv(h: float, s: float, v: float) -> RGBA:
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    r, g, b = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return (round(255 * r), round(255 * g), round(255 * b), 255)


@dataclass
class _Series:
    entity: str
    columns: np.ndarray  # column indices into the channel, in drawing order


@dataclass
class _Channel:
    entity: str
    kind: str  # "scalars" | "points3d" | "arrows3d" | "strip3d" | "transforms"
    data: np.ndarray
    every: int
    radius: float
    color: RGBA | None
    series: list[_Series] = field(default_factory=list)  # scalars
    bodies: list[str] = field(default_factory=list)  # transforms
    ground: float | None = None  # points3d / arrows3d: drawn at this height [m]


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
        self._times = _nanoseconds(np.arange(self.n_ticks) * self.dt)
        self._channels: list[_Channel] = []
        self._sent = 0
        self._closed = False
        self._events: list[tuple[float, str, str]] = []
        self._events_sent = 0
        self._footprints: np.ndarray | None = None
        self._pending_blueprint: StandardBlueprint | None = None
        self._pending_floors: list = []
        self._track: str | None = None
        self.rec = rr.RecordingStream("biped_dcm", make_default=False)
        self.rec.save(str(self.path))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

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
        if kind not in _KINDS:
            raise ValueError(f"unknown channel kind {kind!r}; allowed: {', '.join(_KINDS)}")
        data = np.full((self.n_ticks, dim), np.nan)
        ch = _Channel(entity, kind, data, max(int(every), 1), radius, color)
        if kind in ("points3d", "arrows3d"):
            ch.ground = DRAW_STYLES.get(entity, {}).get("ground") if ground is None else ground
        if kind == "scalars":
            self._style_scalars(ch, dim, names, color, colors, widths)
        elif kind == "transforms":
            if names is None or 7 * len(names) != dim:
                raise ValueError(f"{entity}: a transforms channel needs dim = 7 * len(names)")
            ch.bodies = list(names)
        self._channels.append(ch)
        return data

    def _style_scalars(self, ch, dim, names, color, colors, widths) -> None:
        """Series names, colours and widths; the caller's, else :data:`PLOT_STYLES`'."""
        style = {} if colors is not None else PLOT_STYLES.get(ch.entity, {})
        if "groups" in style:
            for sub, order in style["groups"].items():
                entity = f"{ch.entity}/{sub}"
                ch.series.append(_Series(entity, np.array(order)))
                self._log_series_style(entity, style["names"], style["colors"], style["widths"])
            return
        ch.series = [_Series(ch.entity, np.arange(dim))]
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
            self.rec.log(entity, rr.SeriesLines(**style), static=True)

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
        """Footprints ``(n, 2)`` [m] as flat boxes on the floor, numbered.

        Also frames the standard layout's top view and sizes the floor to them.
        """
        centers = np.asarray(centers, dtype=float)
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
        half = np.array([length / 2, width / 2])
        pts = np.vstack([centers - half, centers + half])
        self._footprints = pts if self._footprints is None else np.vstack([self._footprints, pts])
        self._send_deferred()

    def log_static_path(self, entity: str, points: np.ndarray, color, z: float = 0.002) -> None:
        """A static ground-level polyline ``(n, 2)`` or ``(n, 3)`` [m]."""
        pts = np.asarray(points, dtype=float)
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.full(len(pts), z)])
        self.rec.log(entity, rr.LineStrips3D([pts], colors=[color], radii=[0.003]), static=True)

    def log_static(self, entity: str, archetype) -> None:
        """Anything else static; archetypes built by callers in this module only."""
        self.rec.log(entity, archetype, static=True)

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
            self.rec.log(f"{root}/{g.body}/{g.name}", _geom_archetype(g), static=True)
        self._send_deferred()

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Send the layout the recording opens in.

        A :func:`standard_blueprint` made without footprints waits for
        :meth:`log_static_footprints` (or the first flush) so its top view can frame them.
        """
        if isinstance(blueprint, StandardBlueprint) and blueprint.footprints is None:
            self._pending_blueprint = blueprint
            self._send_deferred()
        else:
            self._pending_blueprint = None
            self.rec.send_blueprint(blueprint)

    def _send_deferred(self, force: bool = False) -> None:
        """Send what waited for the footprints, once they are known (or ``force``)."""
        if self._footprints is None and not force:
            return
        if self._pending_blueprint is not None:
            bp = self._pending_blueprint
            self._pending_blueprint = None
            self.rec.send_blueprint(
                standard_blueprint(bp.extra_3d, self._footprints, bp.track or self._track)
            )
        for g in self._pending_floors:
            self.rec.log("world/floor", _floor_archetype(g, self._footprints), static=True)
        self._pending_floors = []

    # ------------------------------------------------------------------ writing
    def flush(self, upto: int) -> None:
        """Send rows ``[sent, upto)`` of every channel and the new events."""
        self._send_deferred(force=True)
        upto = min(int(upto), self.n_ticks)
        lo = self._sent
        if upto > lo:
            for ch in self._channels:
                start = lo + (-lo) % ch.every
                idx = np.arange(start, upto, ch.every)
                if len(idx) == 0:
                    continue
                for entity, times, columns in _sends(ch, idx, self._times[idx]):
                    self.rec.send_columns(
                        entity, indexes=[rr.TimeColumn(TIMELINE, duration=times)], columns=columns
                    )
            self._sent = upto
        if len(self._events) > self._events_sent:
            new = self._events[self._events_sent :]
            self.rec.send_columns(
                "events",
                indexes=[rr.TimeColumn(TIMELINE, duration=_nanoseconds([e[0] for e in new]))],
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

    def channel(self, entity, dim, kind="scalars", names=None, every=1, radius=0.01, **style):
        return np.full((self.n_ticks, dim), np.nan)

    def event(self, t, text, level="INFO"):
        pass

    def log_robot(self, geoms, root="world/robot"):
        pass

    def __getattr__(self, name):
        if name.startswith(("log_static", "send_blueprint", "flush", "maybe_flush", "close")):
            return lambda *a, **k: None
        raise AttributeError(name)


# ---------------------------------------------------------------------- conversions

_KINDS = ("scalars", "points3d", "arrows3d", "strip3d", "transforms")
_SOLID = rr.components.FillMode.Solid


def _nanoseconds(t_seconds) -> np.ndarray:
    """Times [s] as whole nanoseconds: Rerun truncates float seconds, so tick 1025 at
    1 ms would land on 1.024999999 s, off the grid the events use."""
    return np.round(np.asarray(t_seconds, dtype=float) * 1e9).astype("timedelta64[ns]")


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


def _geom_archetype(g):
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


def _floor_archetype(g, footprints: np.ndarray | None):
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


def _sends(ch: _Channel, idx: np.ndarray, times: np.ndarray):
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
        # A closed polygon of up to k vertices, NaN-padded: rows (n, 3k).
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


# ---------------------------------------------------------------------- layout


def _robot_eye(footprints: np.ndarray | None, track: str | None) -> rrb.EyeControls3D:
    """Behind and left of the robot (it walks away to the right of the screen).

    Tracking keeps the eye's offset from the look target and moves the target with the
    tracked entity; without tracking, the eye stands back far enough to see the walk.
    """
    if track is not None:
        target = np.array([0.0, 0.0, 0.8])
        offset = np.array([-0.7, -2.2, 0.05])
    else:
        lo, hi = (
            (np.array([-0.2, -0.2]), np.array([1.4, 0.5]))
            if footprints is None
            else (footprints.min(axis=0), footprints.max(axis=0))
        )
        center = (lo + hi) / 2
        target = np.array([center[0], center[1], 0.5])
        dist = max(2.2, 1.1 * float(hi[0] - lo[0]))
        offset = np.array([-0.3, -1.0, 0.3]) * dist
    return rrb.EyeControls3D(
        position=(target + offset).tolist(),
        look_target=target.tolist(),
        eye_up=[0.0, 0.0, 1.0],
        tracking_entity=track,
    )


class StandardBlueprint(rrb.Blueprint):
    """:func:`standard_blueprint`'s result; remembers how it was made so that a
    :class:`Recorder` can frame it on the footprints once they are known."""

    extra_3d: bool = False
    footprints: np.ndarray | None = None
    track: str | None = None


def _top_view_eye(
    footprints: np.ndarray | None, aspect: float, min_height: float
) -> rrb.EyeControls3D:
    """An eye straight above the footprints' box, x to the right, y up on the screen."""
    if footprints is None:
        lo, hi = np.array([-0.2, -0.2]), np.array([1.4, 0.5])
    else:
        lo, hi = footprints.min(axis=0), footprints.max(axis=0)
    center = (lo + hi) / 2
    span_x, span_y = hi - lo
    # Rerun's default vertical field of view is about 55 degrees; 15 % margin.
    fov = math.radians(55.0)
    height = 1.15 * max(span_x / aspect, span_y) / (2 * math.tan(fov / 2))
    height = max(height, min_height)
    return rrb.EyeControls3D(
        position=[center[0], center[1] - 1e-3, height],
        look_target=[center[0], center[1], 0.0],
        eye_up=[0.0, 1.0, 0.0],
    )


def standard_blueprint(
    extra_3d: bool = False, footprints: np.ndarray | None = None, track: str | None = None
) -> StandardBlueprint:
    """The layout a run opens in.

    Args:
        extra_3d: the MuJoCo layout: a 3D view that follows the robot, the joint,
            contact and COM plots beside the DCM/ZMP ones; else (point mass) a top view.
        footprints: ``(n, 2)`` [m] points the top view frames (e.g. the footprint
            corners); without them a :class:`Recorder` fills them in from
            :meth:`Recorder.log_static_footprints`.
        track: an entity with geometry the robot view follows (translation only);
            without it a :class:`Recorder` picks the trunk from :meth:`Recorder.log_robot`,
            and with neither the view is a fixed side view of the whole walk.
    """
    fp = None if footprints is None else np.asarray(footprints, dtype=float).reshape(-1, 2)
    grid = rrb.LineGrid3D(visible=True, spacing=0.25, color=(120, 120, 120, 90))
    top = rrb.Spatial3DView(
        name="Top view",
        origin="world",
        eye_controls=_top_view_eye(fp, aspect=1.5, min_height=2.5 if extra_3d else 1.2),
        line_grid=grid,
        background=(250, 250, 250, 255) if not extra_3d else None,
    )

    def ts(name: str, origin: str, corner: str = "LeftTop", legend: bool = True):
        return rrb.TimeSeriesView(
            name=name, origin=origin, plot_legend=rrb.PlotLegend(corner=corner, visible=legend)
        )

    walking = [
        ts("DCM x: planned vs measured [m]", "plots/dcm_x"),
        ts("DCM y: planned vs measured [m]", "plots/dcm_y"),
        ts("ZMP x: planned, command, CoP [m]", "plots/zmp/x"),
        ts("ZMP y: planned, command, CoP [m]", "plots/zmp/y"),
    ]
    push_and_error = rrb.Horizontal(
        ts("Push force [N]", "plots/push", "RightTop"),
        ts("|DCM error| [m]", "plots/dcm_error", "RightTop"),
    )
    log = [
        rrb.TextLogView(name="Events", origin="events"),
        rrb.TextDocumentView(name="Scenario", origin="scenario"),
    ]
    if not extra_3d:
        left = rrb.Vertical(top, rrb.Tabs(*log), row_shares=[3, 1])
        plots = rrb.Vertical(*walking, push_and_error)
        root = rrb.Horizontal(left, plots, column_shares=[3, 2])
    else:
        robot = rrb.Spatial3DView(
            name="Robot" + (" (follows the trunk)" if track else ""),
            origin="world",
            eye_controls=_robot_eye(fp, track),
            line_grid=grid,
        )
        left = rrb.Vertical(robot, rrb.Tabs(top, *log), row_shares=[3, 2])
        mid = rrb.Vertical(*walking, push_and_error)
        right = rrb.Vertical(
            ts("Joint angles [rad] (hue: joint; pale: right leg)", "plots/joints/angle"),
            ts("Joint torques [N m] (colours as angles)", "plots/joints/torque", legend=False),
            ts("Contact force fz [N]", "plots/contact", "RightTop"),
            ts("COM [m]", "plots/com", "RightTop"),
            row_shares=[3, 3, 2, 2],
        )
        root = rrb.Horizontal(left, mid, right, column_shares=[4, 3, 3])
    bp = StandardBlueprint(
        root,
        rrb.TimePanel(timeline=TIMELINE, play_state="paused", state="collapsed"),
        collapse_panels=True,
    )
    bp.extra_3d, bp.footprints, bp.track = extra_3d, fp, track
    return bp
