"""The loop's plots in the recording, filled in blocks from the run's tick table."""

from __future__ import annotations

import numpy as np

from biped_dcm.recording import COLORS
from biped_dcm.run_log import COLUMNS

#: Ticks between two asks whether the recorder should send (it sends about once a
#: second of wall time, the channels filled first).
RECORD_BLOCK = 100


class RunPlots:
    """The loop's recorder channels, filled in blocks from the tick table.

    Per tick the loop writes one row of its table; the plots (and the 3D points every
    10th tick) are copied from it each time the recorder is about to send (a filler of
    the recorder's), and at the end. Only the support polygon is written per tick (every
    10th), since only the backend knows it.
    """

    def __init__(self, rec, table: np.ndarray) -> None:
        self.rec = rec
        self.table = table
        self.done = 0
        self.dcm_x = rec.channel("plots/dcm_x", 2, names=["planned", "measured"])
        self.dcm_y = rec.channel("plots/dcm_y", 2, names=["planned", "measured"])
        self.zmp = rec.channel(
            "plots/zmp",
            6,
            names=["command x", "command y", "CoP x", "CoP y", "planned x", "planned y"],
        )
        self.push = rec.channel("plots/push", 2, names=["fx", "fy"])
        self.dcm_err = rec.channel("plots/dcm_error", 1, names=["|DCM error|"])
        # How far outside the support the controller wanted the ZMP (0 inside): what the
        # clamp took off, which step adjustment and the CMP strategy answer.
        self.clamped = rec.channel("plots/zmp_clamped", 1, names=["|wanted - command|"])
        self.p_dcm_planned = rec.channel(
            "world/dcm/planned", 3, "points3d", every=10, radius=0.012, color=COLORS["planned"]
        )
        self.p_dcm_meas = rec.channel(
            "world/dcm/measured", 3, "points3d", every=10, radius=0.012, color=COLORS["measured"]
        )
        self.p_com = rec.channel(
            "world/com", 3, "points3d", every=10, radius=0.015, color=COLORS["com"]
        )
        self.p_zmp = rec.channel(
            "world/zmp/command", 3, "points3d", every=10, radius=0.012, color=COLORS["zmp"]
        )
        self.p_cop = rec.channel(
            "world/cop", 3, "points3d", every=10, radius=0.01, color=COLORS["cop"]
        )
        self.p_push = rec.channel("world/push", 6, "arrows3d", every=10)
        self.p_support = rec.channel("world/support", 24, "strip3d", every=10)
        rec.add_filler(self.copy)

    def support(self, tick: int, polygon) -> None:
        poly = polygon.vertices
        k = min(len(poly), 8)
        row = self.p_support[tick]
        row[: 3 * k].reshape(k, 3)[:, :2] = poly[:k]
        row[2 : 3 * k : 3] = 0.002

    def copy(self, upto: int) -> None:
        """Copy table rows ``[done, upto)`` into the channels."""
        lo = self.done
        if upto <= lo:
            return
        tb = self.table[lo:upto]
        c = COLUMNS
        dcm_p, dcm_m = tb[:, c["dcm_planned"]], tb[:, c["dcm_measured"]]
        self.dcm_x[lo:upto, 0], self.dcm_x[lo:upto, 1] = dcm_p[:, 0], dcm_m[:, 0]
        self.dcm_y[lo:upto, 0], self.dcm_y[lo:upto, 1] = dcm_p[:, 1], dcm_m[:, 1]
        self.zmp[lo:upto, 0:2] = tb[:, c["zmp_command"]]
        self.zmp[lo:upto, 2:4] = tb[:, c["cop"]]
        self.zmp[lo:upto, 4:6] = tb[:, c["zmp_planned"]]
        self.push[lo:upto] = tb[:, c["push_force"]]
        err = tb[:, c["dcm_true"]] - dcm_p  # what the run is judged on: the true DCM's
        self.dcm_err[lo:upto, 0] = np.hypot(err[:, 0], err[:, 1])
        cut = tb[:, c["zmp_wanted"]] - tb[:, c["zmp_command"]]
        self.clamped[lo:upto, 0] = np.hypot(cut[:, 0], cut[:, 1])
        first = lo + (-lo) % 10
        if first < upto:
            rows = slice(first, upto, 10)
            sub = self.table[rows]
            self.p_dcm_planned[rows, :2] = sub[:, c["dcm_planned"]]
            self.p_dcm_planned[rows, 2] = 0.004
            self.p_dcm_meas[rows, :2] = sub[:, c["dcm_measured"]]
            self.p_dcm_meas[rows, 2] = 0.004
            self.p_com[rows] = sub[:, c["com_measured"]]
            self.p_zmp[rows, :2] = sub[:, c["zmp_command"]]
            self.p_zmp[rows, 2] = 0.003
            self.p_cop[rows, :2] = sub[:, c["cop"]]
            self.p_cop[rows, 2] = 0.003
            scale = 0.01  # 1 cm per N
            self.p_push[rows, :3] = sub[:, c["com_measured"]]
            self.p_push[rows, 3:5] = sub[:, c["push_force"]] * scale
            self.p_push[rows, 5] = 0.0
        self.done = upto
