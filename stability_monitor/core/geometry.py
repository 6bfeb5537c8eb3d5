"""Planar geometry of the support polygon: convex hull and signed margins."""

from __future__ import annotations

import numpy as np

from . import kernels


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of planar points, counter-clockwise, without collinear vertices.

    Andrew's monotone chain (:func:`.kernels.convex_hull_into`): for a handful of sole
    vertices far cheaper than a Qhull call, and exact for degenerate input (segments,
    points).

    Args:
        points: Points [m], shape (N, 2).

    Returns:
        Hull vertices [m], shape (H, 2), counter-clockwise, starting at the lowest-x point.
    """
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    out = np.empty_like(points)
    return out[:kernels.convex_hull_into(points, len(points), out)].copy()


def close_polygon(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One polygon as a batch of one for :func:`signed_margins_batch`: closed and counted."""
    polygon = np.asarray(polygon, dtype=float).reshape(-1, 2)
    closed = np.vstack([polygon, polygon[:1]]) if len(polygon) else np.full((1, 2), np.nan)
    return closed[None], np.array([len(polygon)])


def signed_margins(points: np.ndarray, polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of points to one convex polygon (:func:`signed_margins_batch`).

    Args:
        points: Query points [m], shape (K, 2); NaN rows give NaN results.
        polygon: Convex polygon [m], shape (H, 2), counter-clockwise (as from
            :func:`convex_hull`). With fewer than 3 vertices every point is outside.

    Returns:
        ``(margin, to_boundary)``: margin [m], shape (K,), positive inside, negative outside;
        to_boundary [m], shape (K, 2), from each point to its nearest boundary point.
    """
    closed, counts = close_polygon(polygon)
    margin, to_boundary = signed_margins_batch(
        np.asarray(points, dtype=float).reshape(1, -1, 2), closed, counts)
    return margin[0], to_boundary[0]


def signed_margins_batch(points: np.ndarray, polygon: np.ndarray, counts: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Signed margins of ``K`` points per row against each row's polygon.

    For each point, the nearest point of every edge (the projection clamped to the edge);
    the smallest of those distances is the margin, positive when the point is on the inner
    side of every edge (:func:`.kernels.signed_margin`).

    Args:
        points: (n, K, 2) [m]; NaN points give NaN.
        polygon: (n, H + 1, 2) padded, closed polygons (see :class:`Criteria`).
        counts: (n,) vertex counts; rows with fewer than 3 vertices count every point as
            outside, rows with none give NaN.

    Returns:
        ``(margin (n, K), to_boundary (n, K, 2))``: positive inside; vector from the point
        to its nearest boundary point.
    """
    points = np.ascontiguousarray(points, dtype=float)
    n, k = points.shape[:2]
    margin = np.empty((n, k))
    to_boundary = np.empty((n, k, 2))
    kernels.signed_margins_rows(points, np.ascontiguousarray(polygon, dtype=float),
                                np.ascontiguousarray(counts, dtype=np.int64), margin,
                                to_boundary)
    return margin, to_boundary


def most_violated_edge(point: np.ndarray, polygon: np.ndarray) -> int:
    """The edge ``j`` (vertices ``j``, ``j + 1``) the point lies furthest beyond.

    Args:
        point: (2,) [m].
        polygon: (H >= 3, 2) counter-clockwise polygon [m].
    """
    closed, counts = close_polygon(polygon)
    return int(kernels.most_violated_edge(float(point[0]), float(point[1]), closed[0],
                                          int(counts[0])))
