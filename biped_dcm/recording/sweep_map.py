"""The push map of a sweep in a Rerun recording.

Top view (world frame, z up): the plan's footprints, the pushed step's stance foot in
black, and per phase a closed polygon around the stance foot's centre whose radius in
each push direction is the largest impulse survived (``impulse_max``), drawn at
:data:`METERS_PER_NS` metres per N s, with reference rings every 5 N s; the smallest
impulse that failed is a thin polygon of the same colour. The same margins are plotted
against the direction (timeline ``direction_deg``). Two settings compare by opening
their two recordings.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

#: Drawing scale of the polygons [m per N s].
METERS_PER_NS = 0.03
_PHASE_COLORS = [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14)]
_COLOR_NAMES = ["blue", "red", "green", "purple", "orange"]
_Z = 0.004


def _rect(cx: float, cy: float, length: float, width: float) -> np.ndarray:
    dx, dy = length / 2, width / 2
    return np.array(
        [[cx - dx, cy - dy, _Z], [cx + dx, cy - dy, _Z], [cx + dx, cy + dy, _Z],
         [cx - dx, cy + dy, _Z], [cx - dx, cy - dy, _Z]]
    )  # fmt: skip


def _polygon(center, rows: list[dict], field: str) -> np.ndarray | None:
    pts = []
    for r in sorted(rows, key=lambda r: r["direction_deg"]):
        v = r[field]
        if v is None:
            return None
        a = math.radians(r["direction_deg"])
        rad = METERS_PER_NS * v
        pts.append([center[0] + rad * math.cos(a), center[1] + rad * math.sin(a), _Z])
    pts.append(pts[0])
    return np.array(pts)


def write_sweep_map(path: str | Path, scenario, result: dict) -> Path:
    """Write the map of ``result`` (the sweep's results JSON) to ``path`` (.rrd)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("biped_dcm_sweep", make_default=False)
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    s = result["settings"]
    center = s["stance_foot"]
    length, width = scenario.model.sole_length, scenario.model.sole_width
    feet = [_rect(x, y, length, width) for x, y in scenario.plan.footsteps]
    rec.log(
        "world/footprints",
        rr.LineStrips3D(feet, colors=(150, 150, 150), radii=0.002),
        static=True,
    )
    rec.log(
        "world/stance_foot",
        rr.LineStrips3D([_rect(center[0], center[1], length, width)], colors=(0, 0, 0),
                        radii=0.004),
        static=True,
    )  # fmt: skip
    top = max(s["max_impulse"], 5.0)
    rings, labels, anchors = [], [], []
    for j in np.arange(5.0, top + 1e-9, 5.0):
        a = np.linspace(0.0, 2 * math.pi, 73)
        r = METERS_PER_NS * j
        rings.append(np.c_[center[0] + r * np.cos(a), center[1] + r * np.sin(a), np.full(73, _Z)])
        labels.append(f"{j:g} N s")
        anchors.append([center[0] + r * math.cos(math.radians(-60)),
                        center[1] + r * math.sin(math.radians(-60)), _Z])  # fmt: skip
    rec.log(
        "world/map/rings", rr.LineStrips3D(rings, colors=(200, 200, 200), radii=0.001), static=True
    )
    rec.log(
        "world/map/ring_labels",
        rr.Points3D(anchors, labels=labels, radii=0.001, colors=(120, 120, 120)),
        static=True,
    )
    # The directions' key: short arrows at the stance foot, their labels just outside the
    # outermost ring (at the foot they would cover it and the small margins; the +x one a
    # little above its axis, clear of the footprint ahead).
    arrows = [[0.12, 0.0, 0.0], [0.0, 0.12, 0.0]]
    rec.log(
        "world/map/axes",
        rr.Arrows3D(
            origins=[[center[0], center[1], _Z]] * 2, vectors=arrows, colors=(90, 90, 90),
            radii=0.002,
        ),
        static=True,
    )  # fmt: skip
    out = METERS_PER_NS * (top + 2.0)
    rec.log(
        "world/map/axis_labels",
        rr.Points3D(
            [[center[0] + out, center[1] + 0.12, _Z], [center[0], center[1] + out, _Z]],
            labels=["0 deg: +x, forward", "90 deg: +y, left"], radii=0.001,
            colors=(90, 90, 90),
        ),
        static=True,
    )  # fmt: skip
    phases = sorted({r["phase"] for r in result["cases"]})
    keys = []
    for i, phase in enumerate(phases):
        rows = [r for r in result["cases"] if r["phase"] == phase]
        color = _PHASE_COLORS[i % len(_PHASE_COLORS)]
        name = f"phase_{phase:.3f}".rstrip("0").rstrip(".")
        poly = _polygon(center, rows, "impulse_max")
        t = rows[0]["push_start"]
        keys.append(f"{_COLOR_NAMES[i % len(_COLOR_NAMES)]}: phase {phase:g} (push at {t:.3f} s)")
        rec.log(
            f"world/map/{name}/survived",
            rr.LineStrips3D([poly], colors=color, radii=0.004),
            static=True,
        )  # fmt: skip
        rec.log(
            f"world/map/{name}/survived_points",
            rr.Points3D(poly[:-1], colors=color, radii=0.008),
            static=True,
        )
        fail = _polygon(center, rows, "impulse_fail")
        if fail is not None:
            faded = (*color, 110)
            rec.log(
                f"world/map/{name}/failed",
                rr.LineStrips3D([fail], colors=faded, radii=0.0015),
                static=True,
            )
        rec.log(f"plots/margin/{name}", rr.SeriesLines(colors=color, names=name), static=True)
        ordered = sorted(rows, key=lambda r: r["direction_deg"])
        # The polygon is closed: the plot repeats the first direction at 360 deg.
        for deg, r in [(r["direction_deg"], r) for r in ordered] + [(360.0, ordered[0])]:
            rec.set_time("direction_deg", sequence=int(round(deg)))
            rec.log(f"plots/margin/{name}", rr.Scalars(r["impulse_max"]))
    rec.log(
        "map/legend",
        rr.TextDocument(
            f"{result['name']} ({result['controller']}, {result['backend']}): largest push "
            f"survived per direction, {s['duration']:g} s pushes in step {s['step']}'s "
            f"single support, resolution {s['resolution']:g} N s; polygon radius "
            f"{METERS_PER_NS * 1000:g} mm per N s around the stance foot (black); rings every "
            "5 N s; thin: the smallest push that failed.\n\n" + "; ".join(keys) + ".",
            media_type="text/markdown",
        ),
        static=True,
    )
    r = METERS_PER_NS * top * 1.15
    eye = rrb.EyeControls3D(
        position=[center[0], center[1] - 1e-3, 1.1 * r / math.tan(math.radians(27.5))],
        look_target=[center[0], center[1], 0.0],
        eye_up=[0.0, 1.0, 0.0],
    )
    rec.send_blueprint(
        rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(
                    name="Push map (top view)",
                    origin="world",
                    eye_controls=eye,
                    background=(255, 255, 255, 255),
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(name="Largest push survived [N s]", origin="plots/margin"),
                    rrb.TextDocumentView(name="Legend", origin="map/legend"),
                    row_shares=[3, 1],
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )
    )
    rec.flush()
    rec.disconnect()
    return path
