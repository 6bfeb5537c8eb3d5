"""The compiled kernels called on plain arrays, for the tests.

The monitor runs :mod:`stability_monitor.core.kernels` on whole batches; these adapters
call the same compiled functions on one point, one polygon or one wrench (the
derivations are in the kernels' docstrings).
"""

from __future__ import annotations

import numpy as np

from stability_monitor.core import kernels

_ZERO3 = np.zeros(3)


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


def ground_point_of_wrench(force: np.ndarray, moment: np.ndarray, about: np.ndarray,
                           ground_height: float) -> np.ndarray:
    """Ground point where a wrench's moment has no tangential component.

    Args:
        force: Force in world axes [N], shape (3,).
        moment: Moment about ``about`` in world axes [N m], shape (3,).
        about: Reference point in the world [m], shape (3,).
        ground_height: Height ``h`` of the ground plane [m].

    Returns:
        Point ``(x, y)`` on the ground [m], or NaN when ``|f_z|`` is too small.
    """
    f, m, c = (np.asarray(x, dtype=float) for x in (force, moment, about))
    return np.array(kernels.ground_point(f[0], f[1], f[2], m[0], m[1], c[0], c[1], c[2],
                                         float(ground_height)))


def zram_point(com_in_world: np.ndarray, force: np.ndarray, ground_height: float) -> np.ndarray:
    """ZRAM point (= CMP): ground point of the line through the CoM along ``force`` [m]."""
    return ground_point_of_wrench(force, _ZERO3, com_in_world, ground_height)


def solve_cross(b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    """Minimum-norm ``x`` with ``x × b = c``, and the part of ``c`` no ``x`` can produce.

    ``x × b`` is orthogonal to ``b``, so only ``c_perp = c - b (b·c)/|b|²`` is reachable;
    ``x = (b × c) / |b|²`` gives ``x × b = c_perp`` (by ``(b × c) × b = |b|² c - (b·c) b``)
    and is orthogonal to ``b``, hence of minimum norm.

    Returns:
        ``(x, residual)`` where residual = ``|b·c|/|b|`` is the unsolvable component of
        ``c`` along ``b``; NaN when ``b`` is zero.
    """
    x = np.empty(3)
    residual = kernels.solve_cross(np.ascontiguousarray(b, dtype=float),
                                   np.ascontiguousarray(c, dtype=float), x)
    return x, float(residual)


def paper_edge_shift(zram_xy: np.ndarray, polygon: np.ndarray, com_in_world: np.ndarray,
                     support_force: np.ndarray, sigma: np.ndarray,
                     ground_height: float) -> np.ndarray:
    """The ZRAM paper's strategy 1 (Eq. 10), in numpy: a reference for the step.

    The edge ``JK`` the ZRAM point lies furthest beyond is moved to ``J' = J + d (k x e)``
    with ``d = -e . (GJ x R + sigma) / e . ((k x e) x R)``, ``e = JK / |JK|``.
    """
    count = len(polygon)
    outward = []
    for j in range(count):
        start, end = polygon[j], polygon[(j + 1) % count]
        edge = end - start
        rel = zram_xy - start
        outward.append(-(edge[0] * rel[1] - edge[1] * rel[0]) / np.linalg.norm(edge))
    j = int(np.argmax(outward))
    e2 = polygon[(j + 1) % count] - polygon[j]
    e = np.array([*e2, 0.0]) / np.linalg.norm(e2)
    normal = np.cross([0.0, 0.0, 1.0], e)
    gj = np.array([*polygon[j], ground_height]) - com_in_world
    d = -(e @ (np.cross(gj, support_force) + sigma)) / (e @ np.cross(normal, support_force))
    return d * normal


def com_shift(total_force: np.ndarray, hgdot: np.ndarray) -> tuple[np.ndarray, float]:
    """Strategy 2: CoM displacement ``GG'`` solving ``GG' × (R + Q) = Hdot_G`` [m].

    Returns:
        ``(GG', residual)``, residual [N m] the part of ``Hdot_G`` along ``R + Q``.
    """
    return solve_cross(total_force, hgdot)


def com_acceleration_change(com_to_cop: np.ndarray, hgdot: np.ndarray,
                            mass: float) -> tuple[np.ndarray, float]:
    """Strategy 3: change ``a' - a`` of CoM acceleration that zeroes ``Hdot_G`` [m/s^2].

    From ``GP × m a' = GP × m a - Hdot_G``: ``m (a' - a) × GP = Hdot_G``, whose minimum-norm
    solution is ``m (a' - a) = (GP × Hdot_G) / |GP|²`` (:func:`solve_cross`).

    Returns:
        ``(a' - a, residual)``, residual [N m] the part of ``Hdot_G`` along ``GP``.
    """
    change, residual = solve_cross(com_to_cop, hgdot)
    return change / mass, residual
