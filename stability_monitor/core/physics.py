"""The stability points and recovery strategies for one instant, with their derivations.

These scalar functions are thin wrappers over the compiled row kernels of :mod:`.kernels`
that the monitor runs, so the tests that exercise them exercise
production code.

Conventions: world frame, z up, gravity ``(0, 0, -g)``, ground plane ``z = h``. A wrench is
a force ``f`` [N] and a moment ``tau`` [N m] about a stated point. ``G`` is the CoM.

Derivations (every one is checked against an independent computation in ``test/``):

*Point of a wrench on the ground* (CoP, ZMP, FRI). A wrench ``(f, tau_c)`` about a point
``c`` is the force ``f`` acting at a ground point ``p`` (``p_z = h``) plus a moment normal to
the ground iff the tangential part of ``tau_c - (p - c) x f`` vanishes. The x and y rows of
``(p - c) x f = (dy f_z - dz f_y, dz f_x - dx f_z, .)`` with ``d = p - c``, ``dz = h - c_z``
give ``p_x = c_x + (dz f_x - tau_y) / f_z`` and ``p_y = c_y + (dz f_y + tau_x) / f_z``.

*Model ZMP*. Newton-Euler of the whole robot: ground reaction ``R = m (a - g_vec)`` with
``g_vec = (0, 0, -g)``, and its moment about ``G`` is ``Hdot_G``. Its ground point is the
ZMP: with ``c = G`` the formula above becomes
``ZMP_x = G_x - (G_z - h) a_x / (a_z + g) - Hdot_y / (m (a_z + g))`` and
``ZMP_y = G_y - (G_z - h) a_y / (a_z + g) + Hdot_x / (m (a_z + g))`` (PHYSICS.md's signs).

*ZRAM point*. The line through ``G`` along ``R`` meets the ground at
``A = G - ((G_z - h) / R_z) R``: the ground point of the wrench ``(R, 0)`` about ``G``.
"""

from __future__ import annotations

import numpy as np

from . import kernels
from .geometry import close_polygon

Z_AXIS = np.array([0.0, 0.0, 1.0])
_ZERO3 = np.zeros(3)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``np.cross`` costs ~40 us a call in numpy 2.x)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def ground_point_of_wrench(force: np.ndarray, moment: np.ndarray, about: np.ndarray,
                           ground_height: float) -> np.ndarray:
    """Ground point where a wrench's moment has no tangential component (derivation above).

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


def step_to_capture(zram_xy: np.ndarray, polygon: np.ndarray, com_in_world: np.ndarray,
                    support_force: np.ndarray, other_moment_about_com: np.ndarray,
                    ground_height: float) -> np.ndarray:
    """Strategy 1: edge shift ``d (k × e)`` that brings the ZRAM point into the polygon.

    The edge ``JK`` of the polygon that the ZRAM point ``A`` lies furthest beyond is moved
    to ``J' = J + d (k × e)``, ``e = JK / |JK|``, ``k`` the ground normal. Asking that the
    moment about ``G`` of ``R`` acting on the shifted edge line plus the other moments
    ``sigma`` have no component along ``e`` (ZRAM paper Eq. 10):
    ``e·(GJ' × R + sigma) = 0``, so ``d = -e·(GJ × R + sigma) / e·((k × e) × R)``.

    Args:
        zram_xy: ZRAM point on the ground [m], shape (2,).
        polygon: Support polygon [m], shape (H >= 3, 2), counter-clockwise.
        com_in_world: CoM [m], shape (3,).
        support_force: Ground reaction ``R`` of the support contacts [N], shape (3,).
        other_moment_about_com: ``sigma``: every other moment about ``G`` [N m] (non-support
            contacts, and the normal moment of the ground), shape (3,).
        ground_height: Ground height [m].

    Returns:
        The shift vector in the world [m], shape (3,): zero when the ZRAM point is inside.
    """
    closed, counts = close_polygon(polygon)
    vertices, count = np.ascontiguousarray(closed[0]), int(counts[0])
    zx, zy = (float(x) for x in zram_xy)
    margin, _, _ = kernels.signed_margin(zx, zy, vertices, count)
    step = np.empty(3)
    com, force, sigma = (np.ascontiguousarray(x, dtype=float) for x in (
        com_in_world, support_force, other_moment_about_com))
    kernels.step_to_capture(zx, zy, margin, vertices, count, com, force, sigma,
                            float(ground_height), step)
    return step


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
