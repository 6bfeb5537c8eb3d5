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
        return np.full(len(points), np.nan), np.full((len(points), 2), np.nan)
    following = np.roll(polygon, -1, axis=0)
    ex = following[:, 0] - polygon[:, 0]
    ey = following[:, 1] - polygon[:, 1]
    length2 = ex * ex + ey * ey
    inverse = np.divide(1.0, length2, out=np.zeros(n), where=length2 > 0.0)
    rx = points[:, 0:1] - polygon[:, 0]  # (K, H): from each vertex to each point
    ry = points[:, 1:2] - polygon[:, 1]
    t = (rx * ex + ry * ey) * inverse
    np.clip(t, 0.0, 1.0, out=t)
    dx = t * ex - rx  # from the point to the nearest point of each edge
    dy = t * ey - ry
    dist2 = dx * dx + dy * dy
    finite = np.isfinite(dist2[:, 0])
    best = np.argmin(np.where(finite[:, None], dist2, 0.0), axis=1)
    rows = np.arange(len(points))
    to_boundary = np.column_stack([dx[rows, best], dy[rows, best]])
    distance = np.sqrt(dist2[rows, best])
    inside = (ex * ry - ey * rx >= 0.0).all(axis=1) if n >= 3 else np.zeros(len(points), bool)
    margin = np.where(inside, distance, -distance)
    margin[~finite] = np.nan
    to_boundary[~finite] = np.nan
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
