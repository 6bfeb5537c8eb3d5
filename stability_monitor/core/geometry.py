"""Planar geometry of the support polygon: convex hull and signed margins."""

from __future__ import annotations

import numpy as np


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of planar points, counter-clockwise, without collinear vertices.

    Andrew's monotone chain on Python floats: for a handful of sole vertices this is several
    times cheaper than a Qhull call, and exact for degenerate input (segments, points).

    Args:
        points: Points [m], shape (N, 2).

    Returns:
        Hull vertices [m], shape (H, 2), counter-clockwise, starting at the lowest-x point.
    """
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float).tolist())))
    if len(pts) <= 2:
        return np.asarray(pts, dtype=float).reshape(-1, 2)
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2:
            (ox, oy), (ax, ay) = lower[-2], lower[-1]
            if (ax - ox) * (p[1] - oy) - (ay - oy) * (p[0] - ox) > 0.0:
                break
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2:
            (ox, oy), (ax, ay) = upper[-2], upper[-1]
            if (ax - ox) * (p[1] - oy) - (ay - oy) * (p[0] - ox) > 0.0:
                break
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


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

    Args:
        points: (n, K, 2) [m]; NaN points give NaN.
        polygon: (n, H + 1, 2) padded, closed polygons (see :class:`Criteria`).
        counts: (n,) vertex counts; rows with fewer than 3 vertices count every point as
            outside, rows with none give NaN.

    Returns:
        ``(margin (n, K), to_boundary (n, K, 2))``: positive inside; vector from the point
        to its nearest boundary point. Padding edges have zero length: their nearest point
        is a real vertex, and their inside test is neutral.
    """
    n, k = points.shape[:2]
    if polygon.shape[1] < 2:
        return np.full((n, k), np.nan), np.full((n, k, 2), np.nan)
    start = polygon[:, None, :-1]  # (n, 1, H, 2)
    edge = polygon[:, None, 1:] - start
    ex, ey = edge[..., 0], edge[..., 1]  # (n, 1, H)
    length2 = ex * ex + ey * ey
    with np.errstate(divide='ignore', invalid='ignore'):
        inverse = 1.0 / length2
    inverse[~(length2 > 0.0)] = 0.0
    rel = points[:, :, None, :] - start  # (n, K, H, 2)
    rx, ry = rel[..., 0], rel[..., 1]
    t = (rx * ex + ry * ey) * inverse
    np.maximum(t, 0.0, out=t)
    np.minimum(t, 1.0, out=t)
    offset = edge * t[..., None] - rel  # from the point to the nearest point of each edge
    dist2 = (offset * offset).sum(axis=-1)  # (n, K, H)
    dist2[np.isnan(dist2)] = np.inf
    best = dist2.argmin(axis=-1)  # (n, K)
    flat = best + dist2.shape[-1] * np.arange(n * k).reshape(n, k)
    to_boundary = offset.reshape(-1, 2)[flat.ravel()].reshape(n, k, 2)
    distance = np.sqrt(dist2.ravel()[flat.ravel()]).reshape(n, k)
    side = ex * ry - ey * rx
    inside = ~(side < 0.0).any(axis=-1)
    inside &= (counts >= 3)[:, None]
    margin = np.where(inside, distance, -distance)
    undefined = np.isnan(points).any(axis=-1)
    undefined |= (counts == 0)[:, None]
    margin[undefined] = np.nan
    to_boundary[undefined] = np.nan
    return margin, to_boundary


def most_violated_edges(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Per row, the edge ``j`` (vertices ``j``, ``j + 1``) the point is furthest beyond.

    Args:
        points: (n, 2) [m].
        polygon: (n, H + 1, 2) padded, closed polygons (padding edges never win).
    """
    start = polygon[:, :-1]
    edge = polygon[:, 1:] - start
    length = np.hypot(edge[..., 0], edge[..., 1])
    rel = points[:, None, :] - start
    outward = -(edge[..., 0] * rel[..., 1] - edge[..., 1] * rel[..., 0])
    with np.errstate(divide='ignore', invalid='ignore'):
        outward = np.where(length > 0.0, outward / length, -np.inf)
    return np.asarray(np.argmax(outward, axis=1))


def most_violated_edge(point: np.ndarray, polygon: np.ndarray) -> int:
    """:func:`most_violated_edges` for one point and one polygon (H >= 3, counter-clockwise)."""
    closed, _ = close_polygon(polygon)
    return int(most_violated_edges(np.asarray(point, dtype=float)[None], closed)[0])
