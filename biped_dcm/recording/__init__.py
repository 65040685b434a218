"""Rerun recordings of a run: the only package that imports rerun (see ``recorder``)."""

from biped_dcm.recording.recorder import (
    COLORS,
    DRAW_STYLES,
    PLOT_STYLES,
    RGBA,
    TIMELINE,
    NullRecorder,
    Recorder,
    StandardBlueprint,
    quat_wxyz_to_xyzw,
    series_colors,
    standard_blueprint,
)

__all__ = [
    "COLORS",
    "DRAW_STYLES",
    "PLOT_STYLES",
    "RGBA",
    "TIMELINE",
    "NullRecorder",
    "Recorder",
    "StandardBlueprint",
    "quat_wxyz_to_xyzw",
    "series_colors",
    "standard_blueprint",
]
