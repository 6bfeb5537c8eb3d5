"""Compiled row kernels: every criterion of one measured instant, looped over a batch.

The formulas, each with its derivation in its docstring, grouped by concept: ground points
(CoP, ZMP, ZRAM, FRI), the support polygon (hull, signed margins), the recovery
strategies, and :func:`criteria_rows`, which composes them for a batch. The tests check
each against an independent computation (``test/kernel_calls.py`` calls them on plain
arrays). Compiled with numba: one sample costs a few microseconds instead of the fixed
overhead of a few hundred small numpy calls, so the live node (batches of one) and
``analyze`` (batches of thousands) run the same code at the speed each needs.
Compilations are cached on disk; numba checks only the caching function's own file, so
the kernels stay in this one module (a change anywhere in it recompiles them all).

Conventions: world frame, z up, gravity ``(0, 0, -g)``, ground plane ``z = h``. A wrench
is a force ``f`` [N] and a moment ``tau`` [N m] about a stated point; ``G`` is the CoM.
Polygons are counter-clockwise, stored closed and padded (``count`` vertices, then the
first vertex repeated).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .flags import (
    CONTACT_UNKNOWN,
    CP_OUTSIDE,
    FRI_OUTSIDE,
    NO_SUPPORT,
    ZMP_OUTSIDE,
    ZRAM_OUTSIDE,
)

#: Below this normal force [N] a ground point is undefined.
MIN_NORMAL_FORCE = 1e-6

#: The ground points, in the kernels' order (``points[:, k]``, ``margins[:, k]``); each has
#: a signed margin. Their names, topics and CSV columns: :mod:`stability_monitor.quantities`.
GROUND_POINTS = ('cop', 'zmp', 'fri', 'zram', 'gcom', 'capture_point')
COP, ZMP, FRI, ZRAM, GCOM, CAPTURE_POINT = range(len(GROUND_POINTS))

_NAN = math.nan


@njit(cache=True)
def _finite(x: float) -> float:
    """``x``, or NaN for an infinity (an overflow is as undefined as a NaN)."""
    return x if math.isfinite(x) else _NAN


# ----------------------------------------------------------------------- ground points
@njit(cache=True)
def ground_point(fx: float, fy: float, fz: float, mx: float, my: float, cx: float,
                 cy: float, cz: float, h: float) -> tuple[float, float]:
    """Ground point of the wrench (force f, moment m about the point c); NaN for f_z ~ 0.

    *Derivation.* A wrench ``(f, m_c)`` about ``c`` is the force ``f`` acting at a ground
    point ``p`` (``p_z = h``) plus a moment normal to the ground iff the tangential part of
    ``m_c - (p - c) x f`` vanishes. The x and y rows of
    ``(p - c) x f = (dy f_z - dz f_y, dz f_x - dx f_z, .)``, ``d = p - c``, ``dz = h - c_z``,
    give ``p_x = c_x + (dz f_x - m_y) / f_z`` and ``p_y = c_y + (dz f_y + m_x) / f_z``.

    The points are this of different wrenches:

    * *CoP*: the measured support reaction, its moment about ``G`` (moments of the contact
      wrenches, ZRAM paper Eq. 5), ``c = G``; one contact's CoP: its own wrench.
    * *Model ZMP*: Newton-Euler of the whole robot, ``R = m (a - g_vec)`` with moment
      ``Hdot_G`` about ``G``:
      ``ZMP_x = G_x - (G_z - h) a_x / (a_z + g) - Hdot_y / (m (a_z + g))``,
      ``ZMP_y = G_y - (G_z - h) a_y / (a_z + g) + Hdot_x / (m (a_z + g))``.
    * *ZRAM point* (= CMP): the line through ``G`` along ``R`` meets the ground at
      ``A = G - ((G_z - h) / R_z) R``: the wrench ``(R, 0)`` about ``G``.
    * *FRI point*: the model ZMP of the motion reconstructed with the stance foot at rest
      (:func:`.base_state.fixed_frame_motion`; FRI paper Eq. 6-10, whose x/y labels as
      transcribed are swapped: this form is derived, not copied).
    """
    if not abs(fz) > MIN_NORMAL_FORCE:
        return _NAN, _NAN
    inverse = 1.0 / fz
    dz = h - cz
    return (_finite(cx + (dz * fx - my) * inverse), _finite(cy + (dz * fy + mx) * inverse))


# ----------------------------------------------------------------------- support polygon
@njit(cache=True)
def convex_hull_into(points: np.ndarray, count: int, out: np.ndarray) -> int:
    """Convex hull of ``points[:count]`` (Andrew's monotone chain) into ``out``.

    Counter-clockwise from the lowest-x (then lowest-y) point, without collinear or
    repeated vertices; exact for degenerate input (one point, a segment).

    Returns:
        The number of hull vertices written.
    """
    # Lexicographic insertion sort (a handful of sole vertices), dropping exact repeats.
    order = np.empty((count, 2))
    m = 0
    for k in range(count):
        x, y = points[k, 0], points[k, 1]
        j = m
        while j > 0 and (order[j - 1, 0] > x or (order[j - 1, 0] == x and order[j - 1, 1] > y)):
            j -= 1
        if j > 0 and order[j - 1, 0] == x and order[j - 1, 1] == y:
            continue
        for r in range(m, j, -1):
            order[r, 0], order[r, 1] = order[r - 1, 0], order[r - 1, 1]
        order[j, 0], order[j, 1] = x, y
        m += 1
    if m <= 2:
        for k in range(m):
            out[k, 0], out[k, 1] = order[k, 0], order[k, 1]
        return m
    chain = np.empty((2 * m, 2))
    size = 0
    for sweep in range(2):  # lower hull left to right, then upper hull right to left
        first = size
        for step in range(m):
            k = step if sweep == 0 else m - 1 - step
            px, py = order[k, 0], order[k, 1]
            while size - first >= 2:
                ox, oy = chain[size - 2, 0], chain[size - 2, 1]
                ax, ay = chain[size - 1, 0], chain[size - 1, 1]
                if (ax - ox) * (py - oy) - (ay - oy) * (px - ox) > 0.0:
                    break
                size -= 1
            chain[size, 0], chain[size, 1] = px, py
            size += 1
        size -= 1  # each half's last point starts the other half
    for k in range(size):
        out[k, 0], out[k, 1] = chain[k, 0], chain[k, 1]
    return size


@njit(cache=True)
def signed_margin(px: float, py: float, polygon: np.ndarray, count: int
                  ) -> tuple[float, float, float]:
    """Signed distance of a point to a convex polygon, and the vector to its boundary.

    The nearest point of each edge is the projection clamped to the edge; the smallest of
    those distances is the distance to the boundary, positive when the point is on the
    inner (left) side of every counter-clockwise edge, negative outside. With fewer than 3
    vertices every point is outside; NaN for a NaN point or an empty polygon.

    Returns:
        ``(margin, to_boundary_x, to_boundary_y)``, the vector from the point to the
        nearest point of the boundary.
    """
    if count == 0 or not (math.isfinite(px) and math.isfinite(py)):
        return _NAN, _NAN, _NAN
    best, bx, by = math.inf, _NAN, _NAN
    inside = count >= 3
    for j in range(count):
        sx, sy = polygon[j, 0], polygon[j, 1]
        ex, ey = polygon[j + 1, 0] - sx, polygon[j + 1, 1] - sy
        rx, ry = px - sx, py - sy
        length2 = ex * ex + ey * ey
        t = (rx * ex + ry * ey) * (1.0 / length2) if length2 > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        ox, oy = ex * t - rx, ey * t - ry
        dist2 = ox * ox + oy * oy
        if dist2 < best:
            best, bx, by = dist2, ox, oy
        if ex * ry - ey * rx < 0.0:
            inside = False
    distance = math.sqrt(best)
    return (_finite(distance if inside else -distance), bx, by)


@njit(cache=True)
def signed_margins_rows(points: np.ndarray, polygon: np.ndarray, counts: np.ndarray,
                        margin: np.ndarray, to_boundary: np.ndarray) -> None:
    """:func:`signed_margin` of (n, K, 2) points against (n, H + 1, 2) polygons."""
    for i in range(points.shape[0]):
        for k in range(points.shape[1]):
            margin[i, k], to_boundary[i, k, 0], to_boundary[i, k, 1] = signed_margin(
                points[i, k, 0], points[i, k, 1], polygon[i], counts[i])


# ----------------------------------------------------------------------- recovery
@njit(cache=True)
def most_violated_edge(px: float, py: float, polygon: np.ndarray, count: int) -> int:
    """The edge ``j`` (vertices ``j``, ``j + 1``) the point lies furthest beyond."""
    best, chosen = -math.inf, 0
    for j in range(count):
        ex, ey = polygon[j + 1, 0] - polygon[j, 0], polygon[j + 1, 1] - polygon[j, 1]
        length = math.hypot(ex, ey)
        if not length > 0.0:
            continue
        outward = -(ex * (py - polygon[j, 1]) - ey * (px - polygon[j, 0])) / length
        if outward > best:
            best, chosen = outward, j
    return chosen


@njit(cache=True)
def step_to_capture(zx: float, zy: float, zram_margin: float, polygon: np.ndarray,
                    count: int, com: np.ndarray, force: np.ndarray, sigma: np.ndarray,
                    h: float, out: np.ndarray) -> None:
    """Strategy 1: edge shift ``d (k x e)`` bringing the ZRAM point in, into ``out`` (3,).

    *Derivation* (ZRAM paper Eq. 10). The edge ``JK`` of the polygon that the ZRAM point
    lies furthest beyond is moved to ``J' = J + d (k x e)``, ``e = JK / |JK|``, ``k`` the
    ground normal. Asking that the moment about ``G`` of ``R`` acting on the shifted edge
    line, plus the other moments ``sigma`` (non-support contacts, the ground's normal
    moment), have no component along ``e``: ``e . (GJ' x R + sigma) = 0``, so
    ``d = -e . (GJ x R + sigma) / e . ((k x e) x R)``.

    Zero when the ZRAM point is inside, NaN when undefined.
    """
    out[:] = 0.0
    defined = (math.isfinite(zx) and math.isfinite(zy) and count >= 3
               and math.isfinite(force[0]) and math.isfinite(force[1])
               and math.isfinite(force[2]))
    if not defined:
        out[:] = _NAN
        return
    if not zram_margin < 0.0:
        return
    j = most_violated_edge(zx, zy, polygon, count)
    ex, ey = polygon[j + 1, 0] - polygon[j, 0], polygon[j + 1, 1] - polygon[j, 1]
    length = math.hypot(ex, ey)
    ex, ey = ex / length, ey / length
    nx, ny = -ey, ex  # k x e
    fx, fy, fz = force[0], force[1], force[2]
    # e . ((k x e) x F), and -e . ((J - G) x F + sigma)
    denominator = ex * (ny * fz) + ey * (-nx * fz)
    gx, gy, gz = polygon[j, 0] - com[0], polygon[j, 1] - com[1], h - com[2]
    mx = gy * fz - gz * fy + sigma[0]
    my = gz * fx - gx * fz + sigma[1]
    numerator = -(ex * mx + ey * my)
    if not abs(denominator) > 1e-12:
        out[:] = _NAN
        return
    d = numerator / denominator
    out[0], out[1], out[2] = _finite(d * nx), _finite(d * ny), 0.0


@njit(cache=True)
def solve_cross(b: np.ndarray, c: np.ndarray, out: np.ndarray) -> float:
    """Minimum-norm ``x`` with ``x × b = c`` into ``out``; returns ``|b·c| / |b|``.

    *Derivation.* ``x × b`` is orthogonal to ``b``, so only ``c_perp = c - b (b·c)/|b|²``
    is reachable; ``x = (b × c) / |b|²`` gives ``x × b = c_perp`` (by
    ``(b × c) × b = |b|² c - (b·c) b``) and is orthogonal to ``b``, hence of minimum norm.
    The return value, the part of ``c`` along ``b``, is what no ``x`` can produce.

    Strategy 2 (move the CoM): ``GG' × (R + Q) = Hdot_G``, so ``x = GG'``, ``b = R + Q``.
    Strategy 3 (change the reaction's direction): ``GP × m a' = GP × m a - Hdot_G`` gives
    ``m (a' - a) × GP = Hdot_G``, so ``x = m (a' - a)``, ``b = GP``. NaN when ``b`` is
    (nearly) zero.
    """
    b2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2]
    if not b2 > 1e-18:
        out[:] = _NAN
        return _NAN
    inverse = 1.0 / b2
    out[0] = _finite((b[1] * c[2] - b[2] * c[1]) * inverse)
    out[1] = _finite((b[2] * c[0] - b[0] * c[2]) * inverse)
    out[2] = _finite((b[0] * c[1] - b[1] * c[0]) * inverse)
    return _finite(abs(b[0] * c[0] + b[1] * c[1] + b[2] * c[2]) * math.sqrt(inverse))


# ----------------------------------------------------------------------- a batch
@njit(cache=True)
def criteria_rows(n: int, mass: float, gravity: float, h: float, support: np.ndarray,
                  flags_in: np.ndarray, active: np.ndarray, com: np.ndarray,
                  com_velocity: np.ndarray, dhg: np.ndarray, fri_wrench: np.ndarray,
                  force: np.ndarray, torque: np.ndarray, origin: np.ndarray,
                  sole_xy: np.ndarray, sole_count: np.ndarray, single_sole: np.ndarray,
                  flags: np.ndarray, points: np.ndarray, zram_model: np.ndarray,
                  cop_per_contact: np.ndarray, polygon: np.ndarray, counts: np.ndarray,
                  margins: np.ndarray, vectors: np.ndarray, hgdot_measured: np.ndarray,
                  reaction: np.ndarray, step: np.ndarray, shift: np.ndarray,
                  shift_residual: np.ndarray, change: np.ndarray,
                  change_residual: np.ndarray) -> int:
    """Every criterion of rows ``0..n-1`` (see :func:`.criteria.compute_criteria`).

    ``points`` (n, P, 2) receives the ground points in :data:`GROUND_POINTS` order.

    Returns:
        The widest support polygon's vertex count.
    """
    contacts = force.shape[1]
    weight = mass * gravity
    widest = 0
    moment_at_com = np.empty(3)
    support_force = np.empty(3)
    support_moment = np.empty(3)
    total_force = np.empty(3)
    sigma = np.empty(3)
    com_to_cop = np.empty(3)
    for i in range(n):
        g = com[i]
        # Measured wrenches: moments about G (ZRAM paper Eq. 5) and the support reaction.
        support_force[:] = 0.0
        support_moment[:] = 0.0
        total_force[:] = 0.0
        hgdot_measured[i, :] = 0.0
        all_measured = True
        any_support = False
        for k in range(contacts):
            f, tau, o = force[i, k], torque[i, k], origin[i, k]
            any_support = any_support or (active[i, k] and support[k])
            if math.isnan(f[0]) or math.isnan(f[1]) or math.isnan(f[2]):  # no wrench
                all_measured = False
                cop_per_contact[i, k, :] = _NAN
                continue
            rx, ry, rz = o[0] - g[0], o[1] - g[1], o[2] - g[2]
            moment_at_com[0] = tau[0] + ry * f[2] - rz * f[1]
            moment_at_com[1] = tau[1] + rz * f[0] - rx * f[2]
            moment_at_com[2] = tau[2] + rx * f[1] - ry * f[0]
            for a in range(3):
                total_force[a] += f[a]
                hgdot_measured[i, a] += moment_at_com[a]
                if support[k]:
                    support_force[a] += f[a]
                    support_moment[a] += moment_at_com[a]
            if active[i, k] and support[k]:
                cop_per_contact[i, k, 0], cop_per_contact[i, k, 1] = ground_point(
                    f[0], f[1], f[2], tau[0], tau[1], o[0], o[1], o[2], h)
            else:
                cop_per_contact[i, k, :] = _NAN
        if not all_measured:
            hgdot_measured[i, :] = _NAN
        valid = all_measured and any_support

        # Ground points: CoP and ZRAM from the measured support reaction, model ZMP and
        # ZRAM from R = m a_G - m g_vec with moment Hdot_G about G, FRI from the
        # stance-fixed reconstruction, ground CoM, capture point.
        p = points[i]
        if valid:
            p[COP, 0], p[COP, 1] = ground_point(
                support_force[0], support_force[1], support_force[2], support_moment[0],
                support_moment[1], g[0], g[1], g[2], h)
            p[ZRAM, 0], p[ZRAM, 1] = ground_point(
                support_force[0], support_force[1], support_force[2], 0.0, 0.0,
                g[0], g[1], g[2], h)
        else:
            p[COP, :] = _NAN
            p[ZRAM, :] = _NAN
        d = dhg[i]
        p[ZMP, 0], p[ZMP, 1] = ground_point(d[0], d[1], d[2] + weight, d[3], d[4],
                                            g[0], g[1], g[2], h)
        zram_model[i, 0], zram_model[i, 1] = ground_point(d[0], d[1], d[2] + weight, 0.0, 0.0,
                                                          g[0], g[1], g[2], h)
        w = fri_wrench[i]
        p[FRI, 0], p[FRI, 1] = ground_point(w[0], w[1], w[2], w[3], w[4], w[6], w[7], w[8],
                                            h)
        p[GCOM, 0], p[GCOM, 1] = g[0], g[1]
        height = g[2] - h
        scale = math.sqrt(height / gravity) if height > 1e-6 else _NAN  # 1 / omega
        p[CAPTURE_POINT, 0] = _finite(g[0] + com_velocity[i, 0] * scale)
        p[CAPTURE_POINT, 1] = _finite(g[1] + com_velocity[i, 1] * scale)

        # Support polygon (one upright sole is already convex and ordered) and margins.
        count = sole_count[i]
        if count > 0 and single_sole[i]:
            polygon[i, :count] = sole_xy[i, :count]
        elif count > 0:
            count = convex_hull_into(sole_xy[i], count, polygon[i])
        counts[i] = count
        widest = max(widest, count)
        if count > 0:
            polygon[i, count:] = polygon[i, 0]
        else:
            polygon[i, :] = _NAN
        for k in range(p.shape[0]):
            margins[i, k], vectors[i, k, 0], vectors[i, k, 1] = signed_margin(
                p[k, 0], p[k, 1], polygon[i], count)

        # Recovery strategies from the measured wrenches, with P the measured CoP.
        com_to_cop[0], com_to_cop[1], com_to_cop[2] = (p[COP, 0] - g[0], p[COP, 1] - g[1],
                                                       h - g[2])
        fx, fy, fz = support_force[0], support_force[1], support_force[2]
        hm = hgdot_measured[i]
        sigma[0] = hm[0] - (com_to_cop[1] * fz - com_to_cop[2] * fy)
        sigma[1] = hm[1] - (com_to_cop[2] * fx - com_to_cop[0] * fz)
        sigma[2] = hm[2] - (com_to_cop[0] * fy - com_to_cop[1] * fx)
        if valid:
            step_to_capture(p[ZRAM, 0], p[ZRAM, 1], margins[i, ZRAM], polygon[i], count, g,
                            support_force, sigma, h, step[i])
            reaction[i, :] = support_force
        else:
            step[i, :] = _NAN
            total_force[:] = _NAN
            reaction[i, :] = _NAN
        shift_residual[i] = solve_cross(total_force, hm, shift[i])
        change_residual[i] = solve_cross(com_to_cop, hm, change[i])
        change[i, 0] /= mass
        change[i, 1] /= mass
        change[i, 2] /= mass

        row_flags = flags_in[i]
        if not any_support and not row_flags & CONTACT_UNKNOWN:
            row_flags |= NO_SUPPORT
        if margins[i, ZRAM] < 0.0:
            row_flags |= ZRAM_OUTSIDE
        if margins[i, FRI] < 0.0:
            row_flags |= FRI_OUTSIDE
        if margins[i, ZMP] < 0.0:
            row_flags |= ZMP_OUTSIDE
        if margins[i, CAPTURE_POINT] < 0.0:
            row_flags |= CP_OUTSIDE
        flags[i] = row_flags
    return widest
