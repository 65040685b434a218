"""The commanded CoP clamped into the stance corners' convex hull, inside the compiled QP
assembly (:mod:`biped_dcm.robot.qp_assembly`): :func:`clamp_to_hull` is
``SupportPolygon(pts).clamp(p, margin).zmp`` of :mod:`biped_dcm.support`, with its
tolerances (read from there; tests/test_qp_kernels.py compares the two clamps).
"""

from __future__ import annotations

import math

import numpy as np

from biped_dcm.robot.jit import njit
from biped_dcm.support import INSIDE_TOL, MIN_AREA, REL_AREA

__all__ = ["clamp_to_hull"]


@njit
def _cross(o_x, o_y, a_x, a_y, b_x, b_y) -> float:
    return (a_x - o_x) * (b_y - o_y) - (a_y - o_y) * (b_x - o_x)


@njit
def _chain_add(pts: np.ndarray, hull: np.ndarray, m: int, i: int, floor: int) -> int:
    """Append point ``i`` to the chain ``hull[:m]`` of Andrew's monotone chain, first
    dropping the chain's last points that do not make a left turn with it (keeping at
    least ``floor`` of them); the new chain length."""
    while m >= floor:
        o, a = hull[m - 2], hull[m - 1]
        if _cross(pts[o, 0], pts[o, 1], pts[a, 0], pts[a, 1], pts[i, 0], pts[i, 1]) > 0.0:
            break
        m -= 1
    hull[m] = i
    return m + 1


@njit
def clamp_to_hull(pts: np.ndarray, px: float, py: float, margin: float):
    """``SupportPolygon(pts).clamp((px, py), margin).zmp`` of :mod:`biped_dcm.support`.

    Args:
        pts: (k, >=2) points (their first two columns) [m], k <= 16. px, py: the point
            [m]. margin: keep this far inside every edge [m], >= 0.

    Returns:
        ``(ok, x, y)`` [m]: the point itself if it lies in the hull shrunk by the margin,
        else the nearest point of the shrunk hull (its centroid if the margin swallows
        it); ``ok`` False if the hull has no area (coincident or collinear points).
    """
    n = pts.shape[0]
    order = np.arange(n)
    for i in range(1, n):  # insertion sort by (x, y)
        j = i
        while j > 0:
            a, c = order[j - 1], order[j]
            if pts[a, 0] > pts[c, 0] or (pts[a, 0] == pts[c, 0] and pts[a, 1] > pts[c, 1]):
                order[j - 1], order[j] = c, a
                j -= 1
            else:
                break
    # Andrew's monotone chain, CCW, collinear points dropped.
    hull = np.empty(2 * n + 1, np.int64)
    m = 0
    for ii in range(n):
        m = _chain_add(pts, hull, m, order[ii], 2)
    lower = m + 1
    for ii in range(n - 2, -1, -1):
        m = _chain_add(pts, hull, m, order[ii], lower)
    m -= 1  # the last vertex repeats the first
    if m < 3:
        return False, px, py
    vx = np.empty(m)
    vy = np.empty(m)
    for i in range(m):
        vx[i] = pts[hull[i], 0]
        vy[i] = pts[hull[i], 1]
    area = 0.0
    for i in range(m):
        j = (i + 1) % m
        area += vx[i] * vy[j] - vx[j] * vy[i]
    area *= 0.5
    extent = max(vx.max() - vx.min(), vy.max() - vy.min())
    if area <= REL_AREA * extent * extent:
        return False, px, py
    nx = np.empty(m)
    ny = np.empty(m)
    off = np.empty(m)
    inside = True
    for i in range(m):
        j = (i + 1) % m
        ex, ey = vx[j] - vx[i], vy[j] - vy[i]
        length = math.hypot(ex, ey)
        nx[i], ny[i] = ey / length, -ex / length  # outward unit normal
        off[i] = nx[i] * vx[i] + ny[i] * vy[i]
        if nx[i] * px + ny[i] * py > off[i] - margin + INSIDE_TOL:
            inside = False
    # The shrunk hull, clipped edge by edge (Sutherland-Hodgman), needed both for the
    # "margin swallows the hull" test and for the nearest point.
    sx = vx.copy()
    sy = vy.copy()
    ms = m
    for e in range(m):
        if ms < 3:
            break
        limit = off[e] - margin
        dist = np.empty(ms)
        all_in = True
        for i in range(ms):
            dist[i] = sx[i] * nx[e] + sy[i] * ny[e] - limit
            if dist[i] > 0.0:
                all_in = False
        if all_in:
            continue
        ox = np.empty(2 * ms)
        oy = np.empty(2 * ms)
        mo = 0
        for i in range(ms):
            j = (i + 1) % ms
            in_i, in_j = dist[i] <= 0.0, dist[j] <= 0.0
            if in_i:
                ox[mo], oy[mo] = sx[i], sy[i]
                mo += 1
            if in_i != in_j:
                frac = dist[i] / (dist[i] - dist[j])
                ox[mo] = sx[i] + frac * (sx[j] - sx[i])
                oy[mo] = sy[i] + frac * (sy[j] - sy[i])
                mo += 1
        # drop near-duplicate consecutive vertices (clipping through a vertex)
        ms = 0
        sx = np.empty(mo)
        sy = np.empty(mo)
        for i in range(mo):
            j = (i + 1) % mo
            if math.hypot(ox[i] - ox[j], oy[i] - oy[j]) > 1e-15:
                sx[ms], sy[ms] = ox[i], oy[i]
                ms += 1
    shrunk_area = 0.0
    for i in range(ms):
        j = (i + 1) % ms
        shrunk_area += sx[i] * sy[j] - sx[j] * sy[i]
    if ms < 3 or 0.5 * shrunk_area <= MIN_AREA:
        cx = cy = 0.0
        for i in range(m):
            j = (i + 1) % m
            cr = vx[i] * vy[j] - vx[j] * vy[i]
            cx += (vx[i] + vx[j]) * cr
            cy += (vy[i] + vy[j]) * cr
        return True, cx / (6.0 * area), cy / (6.0 * area)
    if inside:
        return True, px, py
    best, bx, by = np.inf, px, py
    for i in range(ms):
        j = (i + 1) % ms
        ex, ey = sx[j] - sx[i], sy[j] - sy[i]
        u = ((px - sx[i]) * ex + (py - sy[i]) * ey) / (ex * ex + ey * ey)
        u = min(max(u, 0.0), 1.0)
        qx, qy = sx[i] + u * ex, sy[i] + u * ey
        d = (qx - px) * (qx - px) + (qy - py) * (qy - py)
        if d < best:
            best, bx, by = d, qx, qy
    return True, bx, by
