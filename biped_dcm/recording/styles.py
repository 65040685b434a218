"""Colours and default styles of a recording's plots and 3D drawings.

Pure data (no rerun): :data:`COLORS` by role, :data:`PLOT_STYLES` and
:data:`DRAW_STYLES` by channel entity, and :func:`series_colors` for series named after
joints, feet or axes.
"""

from __future__ import annotations

from collections.abc import Sequence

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
    "truth": (160, 160, 165, 255),
    "left_pale": (150, 195, 250, 255),
    "right_pale": (250, 180, 150, 255),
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
    "plots/zmp_clamped": {"colors": [COLORS["zmp"]]},
    # The state estimate against MuJoCo's truth: the truth thick and grey, the estimate
    # thin on top of it; MuJoCo's contacts pale beside the sensed ones.
    **{
        f"plots/estimate/{name}": {
            "colors": [COLORS["truth"], COLORS["measured"]],
            "widths": [4.0, 1.5],
        }
        for name in ("dcm_x", "dcm_y", "com_x", "com_y")
    },
    "plots/estimate/error": {"colors": [COLORS["measured"], COLORS["com"]]},
    "plots/estimate/tilt": {
        "colors": [COLORS["truth"], COLORS["measured"], COLORS["push"]],
        "widths": [4.0, 1.5, 1.5],
    },
    "plots/estimate/contact": {
        "colors": [COLORS["left"], COLORS["left_pale"], COLORS["right"], COLORS["right_pale"]],
        "widths": [1.5, 4.0, 1.5, 4.0],
    },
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
