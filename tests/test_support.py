"""Tests of biped_dcm.support: sole corners, hulls, clamping into support polygons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_dcm.support import (
    ClampResult,
    SupportPolygon,
    clamp_to_polygon,
    convex_polygon,
    sole_corners,
)

LENGTH, WIDTH = 0.22, 0.12


def _area(v: np.ndarray) -> float:
    return 0.5 * sum(
        v[i, 0] * v[(i + 1) % len(v), 1] - v[(i + 1) % len(v), 0] * v[i, 1] for i in range(len(v))
    )


def _brute_nearest_on_boundary(poly: np.ndarray, p: np.ndarray, n: int = 20001) -> np.ndarray:
    """Nearest point to p among densely sampled boundary points of poly."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    pts = np.vstack([a + s * (b - a) for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True)])
    return pts[np.argmin(np.linalg.norm(pts - p, axis=1))]


def _inside_brute(poly: np.ndarray, p: np.ndarray, margin: float = 0.0) -> bool:
    """p at least margin inside every edge line of the CCW polygon (cross products)."""
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        d = b - a
        if (d[0] * (p[1] - a[1]) - d[1] * (p[0] - a[0])) / np.linalg.norm(d) < margin - 1e-12:
            return False
    return True


def _double_support() -> np.ndarray:
    a = sole_corners(np.array([0.0, 0.0]), 0.1, LENGTH, WIDTH)
    b = sole_corners(np.array([0.25, 0.3]), -0.2, LENGTH, WIDTH)
    return convex_polygon(np.vstack([a, b]))


# ---------------------------------------------------------------- sole_corners


def test_sole_corners_geometry():
    """Corners are CCW, centred, of the given length and width, rotated by yaw."""
    rng = np.random.default_rng(0)
    for _ in range(10):
        c = rng.normal(size=2)
        yaw = rng.uniform(-math.pi, math.pi)
        v = sole_corners(c, yaw, LENGTH, WIDTH)
        assert v.shape == (4, 2)
        assert _area(v) == pytest.approx(LENGTH * WIDTH, rel=1e-12)  # positive: CCW
        np.testing.assert_allclose(v.mean(axis=0), c, atol=1e-15)
        np.testing.assert_allclose(v[1] - v[0], LENGTH * np.array([math.cos(yaw), math.sin(yaw)]),
                                   atol=1e-15)  # fmt: skip
        assert np.linalg.norm(v[2] - v[1]) == pytest.approx(WIDTH)


def test_sole_corners_axis_aligned():
    """With yaw 0 the corners are rear-right, front-right, front-left, rear-left."""
    v = sole_corners(np.array([1.0, 2.0]), 0.0, 0.2, 0.1)
    np.testing.assert_allclose(v, [(0.9, 1.95), (1.1, 1.95), (1.1, 2.05), (0.9, 2.05)])


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros(3), 0.0, 0.2, 0.1), "center_xy"),
        ((np.array([np.nan, 0.0]), 0.0, 0.2, 0.1), "center_xy"),
        ((np.zeros(2), math.inf, 0.2, 0.1), "yaw"),
        ((np.zeros(2), 0.0, 0.0, 0.1), "length"),
        ((np.zeros(2), 0.0, 0.2, -0.1), "width"),
        ((np.zeros(2), 0.0, math.nan, 0.1), "length"),
    ],
)
def test_sole_corners_errors(args, match):
    """Bad centre, yaw, length or width is a ValueError naming it."""
    with pytest.raises(ValueError, match=match):
        sole_corners(*args)


# -------------------------------------------------------------- convex_polygon


def test_convex_polygon_of_random_points():
    """The hull is CCW, contains every input point and its vertices are input points."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        pts = rng.normal(size=(int(rng.integers(3, 30)), 2))
        hull = convex_polygon(pts)
        assert _area(hull) > 0
        for p in pts:
            assert _inside_brute(hull, p)
        for v in hull:
            assert np.min(np.linalg.norm(pts - v, axis=1)) == 0.0
        # Every hull vertex is strictly convex (no collinear triples kept).
        for i in range(len(hull)):
            a, b, c = hull[i - 1], hull[i], hull[(i + 1) % len(hull)]
            assert (b - a)[0] * (c - b)[1] - (b - a)[1] * (c - b)[0] > 0


def test_convex_polygon_is_qhulls_hull():
    """On random points and on pairs of rotated soles, the hull's vertices are those of
    scipy's ConvexHull (Qhull, another algorithm), in the same CCW cycle, starting from
    the vertex that comes first in the input."""
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(4)
    for trial in range(200):
        if trial % 2:
            pts = rng.normal(size=(int(rng.integers(3, 20)), 2))
        else:
            pts = np.vstack(
                [sole_corners(rng.normal(0.0, 0.3, 2), rng.uniform(-0.5, 0.5), LENGTH, WIDTH)
                 for _ in range(2)]
            )  # fmt: skip
        ref = list(ConvexHull(pts).vertices)
        first = ref.index(min(ref))
        np.testing.assert_array_equal(convex_polygon(pts), pts[ref[first:] + ref[:first]])


def test_convex_polygon_drops_interior_and_edge_points():
    """Interior points and points on an edge are not hull vertices."""
    square = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], dtype=float)
    pts = np.vstack([square, [(0.5, 0.5), (0.5, 0.0), (1.0, 0.3)]])
    hull = convex_polygon(pts[::-1])
    assert len(hull) == 4
    assert _area(hull) == pytest.approx(1.0)
    assert {tuple(v) for v in hull} == {tuple(v) for v in square}


def test_convex_polygon_of_two_soles():
    """The double-support hull of two soles contains all eight corners and has 6 vertices."""
    hull = _double_support()
    a = sole_corners(np.array([0.0, 0.0]), 0.1, LENGTH, WIDTH)
    b = sole_corners(np.array([0.25, 0.3]), -0.2, LENGTH, WIDTH)
    for p in np.vstack([a, b]):
        assert _inside_brute(hull, p)
    assert len(hull) == 6


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (np.zeros((2, 2)), "at least 3"),
        (np.zeros((4, 3)), r"shape \(k, 2\)"),
        (np.zeros(6), r"shape \(k, 2\)"),
        (np.array([(0, 0), (1, 0), (np.nan, 1)]), "finite"),
        (np.array([(0, 0), (1, 1), (2, 2), (3, 3)], dtype=float), "collinear"),
        (np.ones((5, 2)), "collinear"),
        (np.array([(0, 0), (1, 0), (2, 1e-13)]), "collinear"),
    ],
)
def test_convex_polygon_degenerate_input(points, match):
    """Too few, misshapen, non-finite, coincident or collinear points are a clear ValueError."""
    with pytest.raises(ValueError, match=match):
        convex_polygon(points)


# -------------------------------------------------------------- SupportPolygon


def test_support_polygon_precomputed_geometry():
    """Normals are unit and outward, offsets put every vertex on its edge, centroid is right."""
    v = sole_corners(np.array([0.3, -0.1]), 0.4, LENGTH, WIDTH)
    poly = SupportPolygon(v[::-1])  # any vertex order
    assert len(poly) == 4
    assert poly.area == pytest.approx(LENGTH * WIDTH)
    np.testing.assert_allclose(poly.centroid, (0.3, -0.1), atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(poly.normals, axis=1), 1.0)
    for i in range(4):
        assert poly.normals[i] @ poly.vertices[i] == pytest.approx(poly.offsets[i])
        assert poly.normals[i] @ poly.vertices[(i + 1) % 4] == pytest.approx(poly.offsets[i])
        # Outward: the centroid is on the inner side.
        assert poly.normals[i] @ poly.centroid < poly.offsets[i]
    with pytest.raises(ValueError):
        poly.vertices[0, 0] = 1.0


def test_centroid_of_a_triangle():
    """The area centroid of a triangle is the mean of its vertices."""
    tri = np.array([(0.0, 0.0), (0.3, 0.0), (0.0, 0.6)])
    np.testing.assert_allclose(SupportPolygon(tri).centroid, tri.mean(axis=0), atol=1e-15)


def test_inside_points_unchanged():
    """Points inside the polygon are returned unchanged and not saturated."""
    rng = np.random.default_rng(2)
    poly = SupportPolygon(_double_support())
    n_inside = 0
    for p in rng.uniform([-0.2, -0.2], [0.4, 0.5], size=(500, 2)):
        if _inside_brute(poly.vertices, p):
            n_inside += 1
            res = poly.clamp(p)
            assert isinstance(res, ClampResult)
            assert res.saturated is False
            np.testing.assert_array_equal(res.zmp, p)
            assert poly.contains(p)
    assert n_inside > 50


def test_outside_points_projected_onto_nearest_boundary_point():
    """Outside points go to the nearest boundary point (brute force), flagged saturated."""
    rng = np.random.default_rng(3)
    poly = SupportPolygon(_double_support())
    n_outside = 0
    for p in rng.uniform([-0.5, -0.5], [0.8, 0.8], size=(300, 2)):
        if _inside_brute(poly.vertices, p):
            continue
        n_outside += 1
        res = poly.clamp(p)
        assert res.saturated is True
        assert not poly.contains(p)
        assert poly.contains(res.zmp)
        brute = _brute_nearest_on_boundary(poly.vertices, p)
        assert np.linalg.norm(res.zmp - p) <= np.linalg.norm(brute - p) + 1e-12
        np.testing.assert_allclose(res.zmp, brute, atol=1e-4)
    assert n_outside > 100


def test_margin_on_a_rotated_sole_is_coordinate_clipping():
    """For a rectangle, clamping with a margin equals clipping sole-frame coordinates."""
    rng = np.random.default_rng(4)
    c, yaw, m = np.array([0.1, 0.2]), 0.7, 0.02
    poly = SupportPolygon(sole_corners(c, yaw, LENGTH, WIDTH))
    rot = np.array([(math.cos(yaw), -math.sin(yaw)), (math.sin(yaw), math.cos(yaw))])
    lim = np.array([LENGTH / 2 - m, WIDTH / 2 - m])
    for p in c + rng.normal(size=(200, 2)) * 0.15:
        local = rot.T @ (p - c)
        expected = c + rot @ np.clip(local, -lim, lim)
        res = poly.clamp(p, margin=m)
        np.testing.assert_allclose(res.zmp, expected, atol=1e-12)
        assert res.saturated == bool(np.any(np.abs(local) > lim + 1e-12))
        assert poly.contains(res.zmp, margin=m)
        assert _inside_brute(poly.vertices, res.zmp, margin=m)


def test_margin_on_double_support_hull_matches_brute_force():
    """With a margin, outside points land on the nearest point of the shrunk hull."""
    rng = np.random.default_rng(5)
    poly = SupportPolygon(_double_support())
    m = 0.015
    shrunk = poly.shrunk(m)
    assert shrunk is not None
    for v in shrunk:
        assert _inside_brute(poly.vertices, v, margin=m)
    for p in rng.uniform([-0.4, -0.4], [0.7, 0.7], size=(100, 2)):
        res = poly.clamp(p, margin=m)
        assert res.saturated == (not _inside_brute(poly.vertices, p, margin=m))
        if res.saturated:
            np.testing.assert_allclose(res.zmp, _brute_nearest_on_boundary(shrunk, p), atol=1e-4)
            assert _inside_brute(poly.vertices, res.zmp, margin=m)


def test_margin_that_drops_an_edge():
    """A margin that removes a short edge still gives the exact shrunk polygon."""
    # A square with one corner cut by a short edge; a 0.05 margin swallows that edge.
    poly = SupportPolygon([(0, 0), (1, 0), (1, 0.98), (0.98, 1), (0, 1)])
    shrunk = poly.shrunk(0.05)
    assert len(shrunk) == 4
    np.testing.assert_allclose(
        sorted(map(tuple, shrunk)), sorted([(0.05, 0.05), (0.95, 0.05), (0.95, 0.95),
                                            (0.05, 0.95)]), atol=1e-12
    )  # fmt: skip


def test_margin_swallowing_the_polygon_gives_centroid():
    """If the margin swallows the polygon, the clamp returns its centroid, saturated."""
    poly = SupportPolygon(sole_corners(np.array([0.2, 0.1]), 0.3, LENGTH, WIDTH))
    for margin in (WIDTH / 2 + 1e-6, 0.5):
        assert poly.shrunk(margin) is None
        for p in (np.array([0.2, 0.1]), np.array([5.0, -3.0])):
            res = poly.clamp(p, margin=margin)
            assert res.saturated is True
            np.testing.assert_allclose(res.zmp, (0.2, 0.1), atol=1e-15)
            assert not poly.contains(p, margin=margin)


def test_clamp_to_polygon_wrapper():
    """clamp_to_polygon on vertices or on a SupportPolygon equals SupportPolygon.clamp."""
    verts = _double_support()
    poly = SupportPolygon(verts)
    for p in (np.array([0.1, 0.1]), np.array([1.0, -1.0])):
        for margin in (0.0, 0.01):
            ref = poly.clamp(p, margin)
            for target in (verts, poly):
                res = clamp_to_polygon(p, target, margin)
                np.testing.assert_array_equal(res.zmp, ref.zmp)
                assert res.saturated == ref.saturated


def test_clamp_returns_a_fresh_array():
    """Mutating the clamp result changes neither the input nor the polygon."""
    poly = SupportPolygon(sole_corners(np.zeros(2), 0.0, LENGTH, WIDTH))
    p = np.array([0.0, 0.0])
    res = poly.clamp(p)
    res.zmp[0] = 9.0
    assert p[0] == 0.0
    far = poly.clamp(np.array([9.0, 9.0]))
    far.zmp[:] = 0.0
    np.testing.assert_allclose(poly.clamp(np.array([9.0, 9.0])).zmp, (LENGTH / 2, WIDTH / 2))


@pytest.mark.parametrize(
    ("point", "margin", "match"),
    [
        (np.zeros(3), 0.0, "point"),
        (np.array([np.nan, 0.0]), 0.0, "point"),
        (np.array([0.0, np.inf]), 0.0, "point"),
        (np.zeros(2), -0.01, "margin"),
        (np.zeros(2), math.nan, "margin"),
        (np.zeros(2), math.inf, "margin"),
    ],
)
def test_clamp_errors(point, margin, match):
    """A misshapen or non-finite point, or a negative/non-finite margin, is a ValueError."""
    poly = SupportPolygon(sole_corners(np.zeros(2), 0.0, LENGTH, WIDTH))
    with pytest.raises(ValueError, match=match):
        poly.clamp(point, margin)
    with pytest.raises(ValueError, match=match):
        poly.contains(point, margin)


def test_support_polygon_rejects_degenerate_vertices():
    """A SupportPolygon needs an area: two points or collinear points are a ValueError."""
    with pytest.raises(ValueError, match="at least 3"):
        SupportPolygon(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="collinear"):
        SupportPolygon([(0, 0), (0.1, 0), (0.2, 0)])


def test_the_fast_clamp_equals_the_polygon_clamp():
    """ZmpClamp (the loop's per-tick clamp) returns what SupportPolygon.clamp returns, for
    points inside, near the shrunk boundary and outside, and after a polygon change."""
    from biped_dcm.support import FAST_CLAMP_SLACK, ZmpClamp

    rng = np.random.default_rng(3)
    one = SupportPolygon(sole_corners(np.array([0.1, -0.05]), 0.3, LENGTH, WIDTH))
    other = sole_corners(np.array([0.3, 0.2]), 0.0, LENGTH, WIDTH)
    two = SupportPolygon(convex_polygon(np.vstack([one.vertices, other])))
    margin = 0.01
    clamp = ZmpClamp(margin)
    for poly in (one, two, one):
        points = [poly.centroid + rng.uniform(-0.3, 0.3, size=2) for _ in range(300)]
        # Points on the line through the centroid along each edge's normal, just inside
        # and just outside the fast path's limit and the shrunk edge.
        for n, c in zip(poly.normals, poly.offsets, strict=True):
            depth = c - margin - n @ poly.centroid  # the shrunk edge from the centroid
            for d in (-2 * FAST_CLAMP_SLACK, -0.5 * FAST_CLAMP_SLACK, 0.0, 1e-9, 0.02):
                points.append(poly.centroid + (depth + d) * n)
        for p in points:
            zmp, sat = clamp(poly, p)
            ref = poly.clamp(p, margin)
            np.testing.assert_array_equal(zmp, ref.zmp)
            assert sat == ref.saturated
