"""Rerun recordings of a run: the only package that imports rerun.

Modules (imported when a name of theirs is first asked for: a run that records nothing
never imports rerun):
    recorder    :class:`Recorder` (per-tick channels, static drawings, what is sent
                when; no rerun import of its own)
    writer      ``RrdWriter``: what the recorder sends, as Rerun archetypes and columns,
                to the ``.rrd`` file (the rerun calls)
    writer_process  ``WriterProcess``: the same writer in a child process (``biped-dcm
                run`` uses one, started before its own imports: rerun's import, ~0.4 s,
                and the sends then run on the other core)
    null        :class:`NullRecorder` (``--no-rrd``)
    channels    a channel's buffer and how its rows are drawn
    styles      :data:`COLORS`, :data:`PLOT_STYLES`, :data:`DRAW_STYLES`, series colours
    geoms       MuJoCo geoms as Rerun shapes; MuJoCo -> Rerun quaternion order
    layout      :func:`standard_blueprint`, the layout a run opens in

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
    world/robot/<body>/<geom>    its geoms, static, in the body frame (``Recorder.log_robot``)
    plots/dcm_x, plots/dcm_y     planned vs measured DCM per axis
    plots/zmp/x, plots/zmp/y     planned vs commanded ZMP vs CoP per axis
    plots/push, plots/dcm_error  push force, |DCM error|
    plots/zmp_clamped            |wanted - commanded ZMP|: how far outside the support the
                                 controller wanted it (0 when the clamp took nothing off)
    plots/joints/angle|torque    12 series each, named after the joints (MuJoCo)
    plots/contact/...            vertical contact force per foot (MuJoCo)
    plots/com                    measured COM (MuJoCo)
    events                   step switches, pushes, falls (text log)
    scenario                 the resolved scenario (static text document)
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING

# Rerun's own log lines (its file writer's errors on a full disk, say) would go to stderr
# beside biped-dcm's one-line message; the Recorder reports a failed write itself. Set
# here, before any module of this package can import rerun.
os.environ.setdefault("RUST_LOG", "off")

if TYPE_CHECKING:
    from biped_dcm.recording.channels import TIMELINE
    from biped_dcm.recording.geoms import quat_wxyz_to_xyzw
    from biped_dcm.recording.layout import StandardBlueprint, standard_blueprint
    from biped_dcm.recording.null import NullRecorder
    from biped_dcm.recording.recorder import Recorder
    from biped_dcm.recording.styles import COLORS, DRAW_STYLES, PLOT_STYLES, RGBA, series_colors

#: The module of each public name.
_MODULES = {
    "COLORS": "styles",
    "DRAW_STYLES": "styles",
    "PLOT_STYLES": "styles",
    "RGBA": "styles",
    "series_colors": "styles",
    "TIMELINE": "channels",
    "quat_wxyz_to_xyzw": "geoms",
    "StandardBlueprint": "layout",
    "standard_blueprint": "layout",
    "NullRecorder": "null",
    "Recorder": "recorder",
}


def __getattr__(name: str):
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULES))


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
