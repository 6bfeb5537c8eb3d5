"""Support polygon geometry against brute force (hypothesis property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import ConvexHull

from kernel_calls import convex_hull, signed_margins

coords = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, width=64)
point_sets = arrays(np.float64, st.tuples(st.integers(3, 12), st.just(2)), elements=coords)


def _brute_force_margin(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance to densely sampled boundary; sign from Qhull's half-planes."""
    ts = np.linspace(0.0, 1.0, 4001)[:, None]
    boundary = np.vstack([a + ts * (b - a)
                          for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True)])
    distance = float(np.min(np.linalg.norm(boundary - point, axis=1)))
    hull = ConvexHull(polygon)
    inside = bool(np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] <= 0.0))
    return distance if inside else -distance


@settings(max_examples=200, deadline=None)
@given(point_sets)
def test_hull_matches_qhull(points: np.ndarray) -> None:
    d = points[2:] - points[0]
    e = points[1] - points[0]
    if np.abs(e[0] * d[:, 1] - e[1] * d[:, 0]).max(initial=0.0) < 1e-6:
        return  # (near-)collinear: Qhull refuses, ours returns a segment
    ours = convex_hull(points)
    reference = ConvexHull(points)
    # Counter-clockwise, with Qhull's area, and every input point inside or on it.
    x, y = ours[:, 0], ours[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert np.isclose(area, reference.volume, rtol=1e-9, atol=1e-12)
    margin, _ = signed_margins(points, ours)
    assert (margin >= -1e-12).all()
    # Every hull vertex is an input point.
    assert all(np.any(np.all(points == v, axis=1)) for v in ours)


@settings(max_examples=200, deadline=None)
@given(point_sets, arrays(np.float64, (2,), elements=st.floats(-2.0, 2.0, width=64)))
def test_signed_margin_matches_brute_force(points: np.ndarray, query: np.ndarray) -> None:
    polygon = convex_hull(points)
    x, y = polygon[:, 0], polygon[:, 1]
    if len(polygon) < 3 or 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 1e-3:
        return
    margin, to_boundary = signed_margins(query[None, :], polygon)
    expected = _brute_force_margin(query, polygon)
    spacing = np.linalg.norm(np.roll(polygon, -1, axis=0) - polygon, axis=1).max() / 4000
    assert abs(margin[0] - expected) <= spacing + 1e-12  # sampling error of the brute force
    assert np.isclose(np.linalg.norm(to_boundary[0]), abs(margin[0]), atol=1e-12)
    # The vector lands on the boundary: the landing point has margin zero.
    landing, _ = signed_margins((query + to_boundary[0])[None, :], polygon)
    assert abs(landing[0]) < 1e-9


def test_margin_of_a_square() -> None:
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    polygon = convex_hull(square)
    margin, vectors = signed_margins(np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0],
                                               [2.0, 2.0], [np.nan, 0.0]]), polygon)
    assert np.allclose(margin[:4], [1.0, 0.5, -2.0, -np.sqrt(2.0)])
    assert np.allclose(vectors[2], [-2.0, 0.0])
    assert np.allclose(vectors[3], [-1.0, -1.0])
    assert np.isnan(margin[4])


def test_degenerate_polygons_count_as_outside() -> None:
    margin, _ = signed_margins(np.array([[0.0, 0.0]]), np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert margin[0] <= 0.0
    margin, _ = signed_margins(np.array([[0.5, 1.0]]), np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert np.isclose(margin[0], -1.0)
    margin, _ = signed_margins(np.array([[0.0, 0.0]]), np.zeros((0, 2)))
    assert np.isnan(margin[0])
