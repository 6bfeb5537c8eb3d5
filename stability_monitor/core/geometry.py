"""Planar geometry of the support polygon: convex hull and signed margins."""

from __future__ import annotations

import numpy as np


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of planar points, counter-clockwise, without collinear vertices.

    Andrew's monotone chain; a handful of sole vertices makes this cheaper than a general
    Qhull call, and the result is exact for the degenerate cases (segments, single points).

    Args:
        points: Points [m], shape (N, 2).

    Returns:
        Hull vertices [m], shape (H, 2), counter-clockwise, starting at the lowest-x point.
    """
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return np.asarray(pts, dtype=float).reshape(-1, 2)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1], dtype=float)


def signed_margins(points: np.ndarray, polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of points to a convex polygon, and the vector to its nearest boundary.

    Args:
        points: Query points [m], shape (K, 2); NaN rows give NaN results.
        polygon: Convex polygon [m], shape (H, 2), counter-clockwise (as from
            :func:`convex_hull`). With fewer than 3 vertices every point is outside.

    Returns:
        ``(margin, to_boundary)``: margin [m], shape (K,), positive inside, negative outside;
        to_boundary [m], shape (K, 2), from each point to its nearest boundary point.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(polygon)
    if n == 0:
        nan = np.full(len(points), np.nan)
        return nan, np.full((len(points), 2), np.nan)
    start = polygon
    edge = np.roll(polygon, -1, axis=0) - polygon if n > 1 else np.zeros((1, 2))
    rel = points[:, None, :] - start[None, :, :]  # (K, H, 2)
    length2 = np.einsum('hi,hi->h', edge, edge)
    safe = np.where(length2 > 0.0, length2, 1.0)
    t = np.clip(np.einsum('khi,hi->kh', rel, edge) / safe, 0.0, 1.0)
    nearest = start[None, :, :] + t[..., None] * edge[None, :, :]
    offset = nearest - points[:, None, :]
    dist2 = np.einsum('khi,khi->kh', offset, offset)
    best = np.argmin(np.where(np.isnan(dist2), np.inf, dist2), axis=1)
    rows = np.arange(len(points))
    to_boundary = offset[rows, best]
    distance = np.sqrt(dist2[rows, best])
    if n >= 3:
        side = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]
        inside = np.all(side >= 0.0, axis=1)
    else:
        inside = np.zeros(len(points), dtype=bool)
    margin = np.where(inside, distance, -distance)
    bad = ~np.isfinite(points).all(axis=1)
    margin[bad] = np.nan
    to_boundary[bad] = np.nan
    return margin, to_boundary


def most_violated_edge(point: np.ndarray, polygon: np.ndarray) -> int:
    """Index ``j`` of the edge (polygon[j], polygon[j+1]) whose outer side ``point`` is most on.

    Args:
        point: Point [m], shape (2,).
        polygon: Convex polygon [m], shape (H >= 3, 2), counter-clockwise.
    """
    edge = np.roll(polygon, -1, axis=0) - polygon
    rel = point[None, :] - polygon
    length = np.linalg.norm(edge, axis=1)
    outward = -(edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0]) / np.where(length > 0, length, 1)
    return int(np.argmax(outward))
