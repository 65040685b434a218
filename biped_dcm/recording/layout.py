"""The layout a recording opens in: :func:`standard_blueprint` and its camera eyes."""

from __future__ import annotations

import math

import numpy as np
import rerun.blueprint as rrb

from biped_dcm.recording.channels import TIMELINE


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
        extra_3d: the MuJoCo layout: a 3D view that follows the robot, beside the DCM/ZMP
            plots tabs of the state estimate against the truth (open), of the joint,
            contact and COM plots, and of the sensor readings; else (point mass) a top
            view.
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
        # Behind the DCM error, how far outside the support the controller wanted the
        # ZMP (what the clamp took off: what step adjustment and the CMP strategy answer).
        rrb.Tabs(
            ts("|DCM error| [m]", "plots/dcm_error", "RightTop"),
            ts("ZMP clamp [m]", "plots/zmp_clamped", "RightTop"),
            active_tab=0,
        ),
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
        joints = rrb.Vertical(
            ts("Joint angles [rad] (hue: joint; pale: right leg)", "plots/joints/angle"),
            ts("Joint torques [N m] (colours as angles)", "plots/joints/torque", legend=False),
            ts("Contact force fz [N]", "plots/contact", "RightTop"),
            ts("COM [m]", "plots/com", "RightTop"),
            row_shares=[3, 3, 2, 2],
            name="Joints",
        )
        # The state estimate against MuJoCo's truth (the tab the recording opens on).
        estimate = rrb.Vertical(
            ts("Estimation error [m]: |DCM|, |COM|", "plots/estimate/error", "RightTop"),
            ts("DCM x [m]: true vs estimated", "plots/estimate/dcm_x"),
            ts("DCM y [m]: true vs estimated", "plots/estimate/dcm_y"),
            ts("COM x [m]: true vs estimated", "plots/estimate/com_x"),
            ts("COM y [m]: true vs estimated", "plots/estimate/com_y"),
            ts("Pelvis tilt [rad]: true, estimated, error", "plots/estimate/tilt", "RightTop"),
            ts("Contact: sensed vs MuJoCo (left 0-1, right 2-3)", "plots/estimate/contact"),
            name="Estimate",
        )
        sensors = rrb.Vertical(
            ts("Gyroscope [rad/s]", "plots/sensors/gyro"),
            ts("Accelerometer [m/s^2]", "plots/sensors/accel"),
            ts("Ankle force [N]", "plots/sensors/ankle_force"),
            ts("Ankle torque [N m]", "plots/sensors/ankle_torque"),
            ts("Encoders [rad]", "plots/sensors/encoders", legend=False),
            name="Sensors",
        )
        right = rrb.Tabs(estimate, joints, sensors, active_tab=0)
        root = rrb.Horizontal(left, mid, right, column_shares=[4, 3, 3])
    bp = StandardBlueprint(
        root,
        rrb.TimePanel(timeline=TIMELINE, play_state="paused", state="collapsed"),
        collapse_panels=True,
    )
    bp.extra_3d, bp.footprints, bp.track = extra_3d, fp, track
    return bp
