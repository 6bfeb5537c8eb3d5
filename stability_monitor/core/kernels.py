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

from .flags import (
    ACCELERATION_UNKNOWN,
    CONTACT_UNKNOWN,
    CP_OUTSIDE,
    FLIGHT,
    FRI_OUTSIDE,
    NO_SUPPORT,
    OTHERS_UNKNOWN,
    WRENCH_INVALID,
    WRENCH_MISSING,
    WRENCH_OK,
    ZMP_OUTSIDE,
    ZRAM_OUTSIDE,
)
from .jit import njit
from .layout import CAPTURE_POINT, COP, FRI, GCOM, ZMP, ZRAM

#: Below this normal force [N] a ground point is undefined.
MIN_NORMAL_FORCE = 1e-6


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


@njit(cache=True)
def cop_on_plane(fx: float, fy: float, fz: float, mx: float, my: float, mz: float,
                 cx: float, cy: float, cz: float, qx: float, qy: float, qz: float,
                 nx: float, ny: float, nz: float) -> tuple[float, float, float]:
    """The CoP of a contact's wrench on its own sole plane (point q, unit normal n).

    *Derivation.* The wrench ``(f, m_c)`` about ``c`` is ``f`` acting at ``p`` plus a moment
    along ``n`` iff ``m_c - (p - c) x f`` is parallel to ``n``. Take
    ``p = c + (n x m_c) / (n . f) + t f``: with ``(n x m) x f = m (n . f) - n (m . f)`` the
    moment about ``p`` is ``n (m_c . f) / (n . f)``, parallel to ``n`` for any ``t``, and
    ``t = (q - c) . n / (n . f)`` puts ``p`` on the plane (``(n x m) . n = 0``). For a
    horizontal sole (``n = z``) this is :func:`ground_point` at the sole's height; moving
    the CoP along the force line to another height instead errs by ``dz f_t / f_n``.
    NaN when ``n . f`` is too small.
    """
    fn = nx * fx + ny * fy + nz * fz
    if not abs(fn) > MIN_NORMAL_FORCE:
        return _NAN, _NAN, _NAN
    inverse = 1.0 / fn
    t = ((qx - cx) * nx + (qy - cy) * ny + (qz - cz) * nz) * inverse
    return (_finite(cx + (ny * mz - nz * my) * inverse + t * fx),
            _finite(cy + (nz * mx - nx * mz) * inverse + t * fy),
            _finite(cz + (nx * my - ny * mx) * inverse + t * fz))


@njit(cache=True)
def friction_use(fx: float, fy: float, fz: float, nx: float, ny: float, nz: float,
                 mu: float, out: np.ndarray) -> None:
    """A contact's friction use into ``out`` (3,): ``f_t / f_n`` (x, y), ``mu - |f_t| / f_n``.

    ``f_n = f . n`` along the sole normal, ``f_t = f - f_n n`` (world axes); Coulomb's
    law holds while ``|f_t| <= mu f_n``, so a negative margin predicts slip. NaN when
    the contact does not push (``f_n`` too small).
    """
    fn = nx * fx + ny * fy + nz * fz
    if not fn > MIN_NORMAL_FORCE:
        out[:] = _NAN
        return
    tx, ty, tz = fx - fn * nx, fy - fn * ny, fz - fn * nz
    out[0] = tx / fn
    out[1] = ty / fn
    out[2] = mu - math.sqrt(tx * tx + ty * ty + tz * tz) / fn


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
#: Rows of the per-row vectors (``vectors3[:, k]``).
(HGDOT_MEASURED, REACTION, STEP, COM_SHIFT, COM_ACCELERATION, EXTERNAL_FORCE,
 EXTERNAL_TORQUE, FRI_MOMENT) = range(8)
VECTORS = 8
#: Columns of the per-contact outputs (``per_contact[:, c, k]``): its CoP on its sole
#: plane (x, y, z), its friction use (tangential over normal force, x, y, and the margin).
CONTACT_COP, CONTACT_FRICTION = 0, 3
#: Below this fraction of the weight, the ground reaction is no ground reaction: flight.
FLIGHT_FRACTION = 0.05


@njit(cache=True)
def criteria_rows(n: int, mass: float, gravity: float, h: float, support: np.ndarray,
                  mu: np.ndarray, flags_in: np.ndarray, active: np.ndarray,
                  com: np.ndarray, com_velocity: np.ndarray, dhg: np.ndarray,
                  fri_wrench: np.ndarray, force: np.ndarray, torque: np.ndarray,
                  origin: np.ndarray, contact_total: np.ndarray, plane_point: np.ndarray,
                  plane_normal: np.ndarray,
                  sole_xy: np.ndarray, sole_count: np.ndarray, single_sole: np.ndarray,
                  flags: np.ndarray, points: np.ndarray, ground_z: np.ndarray,
                  zram_model: np.ndarray, per_contact: np.ndarray, polygon: np.ndarray,
                  counts: np.ndarray, margins: np.ndarray, vectors: np.ndarray,
                  vectors3: np.ndarray, residuals: np.ndarray) -> int:
    """Every criterion of rows ``0..n-1`` (see :func:`.criteria.compute_criteria`).

    Per row: the measured wrenches' moments about ``G`` (ZRAM paper Eq. 5), split into the
    support contacts' (the ground reaction ``R``) and the others' (hands, tools: ``Q``,
    moments ``GS x Q + tau``); each support contact's CoP on its own sole plane; the
    support plane, horizontal at the height of those CoPs (weighted by their vertical
    forces; ``h`` without any), an assumption when the soles are not coplanar (a foot on
    a step: the robot's ground points then lie between the two heights); the ground
    points on it: the measured CoP and ZRAM point from
    ``R`` (the feet only), the model ZMP and ZRAM point from the *ground part* of the
    model reaction ``m (a - g_vec) - sum Q`` with moment ``Hdot_G - sum (GS x Q + tau)``
    (PHYSICS.md: a hand push must not move them), the FRI from the stance-fixed
    reconstruction's ground part, the ground CoM and the capture point; each contact's
    friction use; the support polygon and every
    point's signed margin; the recovery suggestions; the external wrench; the FRI's
    unbalanced moment. With ``|R_z|`` below :data:`FLIGHT_FRACTION` of the weight
    (measured, or the model's ground part) the ground points are undefined (flight).

    ``points`` (n, P, 2) receives the ground points in :data:`.layout.GROUND_POINTS` order,
    ``vectors3`` (n, :data:`VECTORS`, 3) the vectors named above it, ``per_contact``
    (n, C, 6) the per-contact outputs, ``residuals`` (n, 2) the strategies' residuals.

    Returns:
        The widest support polygon's vertex count.
    """
    contacts = force.shape[1]
    weight = mass * gravity
    flight_force = FLIGHT_FRACTION * weight
    widest = 0
    moment = np.empty(3)
    support_force = np.empty(3)
    support_moment = np.empty(3)
    other_force = np.empty(3)
    other_moment = np.empty(3)
    total_force = np.empty(3)
    com_to_cop = np.empty(3)
    ground = np.empty(6)
    fri_force = np.empty(3)
    fri_moment = np.empty(3)
    for i in range(n):
        g = com[i]
        row_flags = flags_in[i]
        out = vectors3[i]
        # Measured wrenches: moments about G (ZRAM paper Eq. 5), support and others.
        support_force[:] = 0.0
        support_moment[:] = 0.0
        other_force[:] = 0.0
        other_moment[:] = 0.0
        total_force[:] = 0.0
        out[HGDOT_MEASURED] = 0.0
        support_measured = True
        others_measured = True
        any_support = False
        plane_sum = 0.0
        plane_weight = 0.0
        for k in range(contacts):
            f, tau, o = force[i, k], torque[i, k], origin[i, k]
            c_out = per_contact[i, k]
            c_out[:] = _NAN
            on_support = active[i, k] and support[k]
            any_support = any_support or on_support
            if math.isnan(f[0]) or math.isnan(f[1]) or math.isnan(f[2]):  # no wrench
                if support[k]:
                    support_measured = False
                else:
                    others_measured = False
                continue
            rx, ry, rz = o[0] - g[0], o[1] - g[1], o[2] - g[2]
            moment[0] = tau[0] + ry * f[2] - rz * f[1]
            moment[1] = tau[1] + rz * f[0] - rx * f[2]
            moment[2] = tau[2] + rx * f[1] - ry * f[0]
            for a in range(3):
                total_force[a] += f[a]
                out[HGDOT_MEASURED, a] += moment[a]
                if support[k]:
                    support_force[a] += f[a]
                    support_moment[a] += moment[a]
                else:
                    other_force[a] += f[a]
                    other_moment[a] += moment[a]
            q, nrm = plane_point[i, k], plane_normal[i, k]
            if on_support:
                c_out[0], c_out[1], c_out[2] = cop_on_plane(
                    f[0], f[1], f[2], tau[0], tau[1], tau[2], o[0], o[1], o[2],
                    q[0], q[1], q[2], nrm[0], nrm[1], nrm[2])
                if not math.isnan(c_out[2]) and f[2] > 0.0:
                    plane_sum += c_out[2] * f[2]
                    plane_weight += f[2]
            if active[i, k]:
                friction_use(f[0], f[1], f[2], nrm[0], nrm[1], nrm[2], mu[k],
                             c_out[CONTACT_FRICTION:])
        all_measured = support_measured and others_measured
        if not all_measured:
            out[HGDOT_MEASURED] = _NAN
        if not others_measured:
            row_flags |= OTHERS_UNKNOWN
        # The support plane: the height of the contacts' CoPs (on their soles), weighted
        # by their vertical forces; a tipping foot's CoP is on its edge, on the ground.
        hs = plane_sum / plane_weight if plane_weight > 0.0 else h
        ground_z[i] = hs
        measured = support_measured and any_support
        flight = measured and support_force[2] < flight_force

        # The model reaction's ground part (hands and tools removed).
        d = dhg[i]
        for a in range(3):
            ground[a] = d[a] - other_force[a]
            ground[3 + a] = d[3 + a] - other_moment[a]
        ground[2] += weight
        if not math.isnan(ground[2]) and ground[2] < flight_force:
            flight = True
        if flight:
            row_flags |= FLIGHT

        # Ground points on the support plane.
        p = points[i]
        if measured and not flight:
            p[COP, 0], p[COP, 1] = ground_point(
                support_force[0], support_force[1], support_force[2], support_moment[0],
                support_moment[1], g[0], g[1], g[2], hs)
            p[ZRAM, 0], p[ZRAM, 1] = ground_point(
                support_force[0], support_force[1], support_force[2], 0.0, 0.0,
                g[0], g[1], g[2], hs)
        else:
            p[COP, :] = _NAN
            p[ZRAM, :] = _NAN
        if others_measured and not flight:
            p[ZMP, 0], p[ZMP, 1] = ground_point(ground[0], ground[1], ground[2], ground[3],
                                                ground[4], g[0], g[1], g[2], hs)
            zram_model[i, 0], zram_model[i, 1] = ground_point(
                ground[0], ground[1], ground[2], 0.0, 0.0, g[0], g[1], g[2], hs)
        else:
            p[ZMP, :] = _NAN
            zram_model[i, :] = _NAN
        w = fri_wrench[i]
        for a in range(3):
            fri_force[a] = w[a] - other_force[a]
            fri_moment[a] = w[3 + a] - other_moment[a]
        if others_measured and not flight:
            p[FRI, 0], p[FRI, 1] = ground_point(fri_force[0], fri_force[1], fri_force[2],
                                                fri_moment[0], fri_moment[1],
                                                w[6], w[7], w[8], hs)
        else:
            p[FRI, :] = _NAN
        p[GCOM, 0], p[GCOM, 1] = g[0], g[1]
        height = g[2] - hs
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

        # Strategy 1, the step: from the nearest polygon point to the ZRAM point.
        zram_margin = margins[i, ZRAM]
        if math.isnan(zram_margin) or count < 3:
            out[STEP] = _NAN
        elif zram_margin < 0.0:
            out[STEP, 0], out[STEP, 1] = -vectors[i, ZRAM, 0], -vectors[i, ZRAM, 1]
            out[STEP, 2] = 0.0
        else:
            out[STEP] = 0.0
        # Strategies 2 and 3, with every measured wrench and P the measured CoP.
        hm = out[HGDOT_MEASURED]
        com_to_cop[0], com_to_cop[1], com_to_cop[2] = (p[COP, 0] - g[0], p[COP, 1] - g[1],
                                                       hs - g[2])
        if all_measured and any_support:
            out[REACTION] = support_force
            residuals[i, 0] = solve_cross(total_force, hm, out[COM_SHIFT])
        else:
            out[REACTION] = _NAN
            out[COM_SHIFT] = _NAN
            residuals[i, 0] = _NAN
        residuals[i, 1] = solve_cross(com_to_cop, hm, out[COM_ACCELERATION])
        for a in range(3):
            out[COM_ACCELERATION, a] /= mass
        # External wrench: what the model needs beyond every measured contact, from the
        # contacts' sum delayed like the model's accelerations (``contact_total``: force,
        # moment about the world origin; about G: ``M - G x F``).
        ct = contact_total[i]
        if all_measured:
            for a in range(3):
                out[EXTERNAL_FORCE, a] = d[a] - ct[a]
            out[EXTERNAL_FORCE, 2] += weight
            out[EXTERNAL_TORQUE, 0] = d[3] - (ct[3] - (g[1] * ct[2] - g[2] * ct[1]))
            out[EXTERNAL_TORQUE, 1] = d[4] - (ct[4] - (g[2] * ct[0] - g[0] * ct[2]))
            out[EXTERNAL_TORQUE, 2] = d[5] - (ct[5] - (g[0] * ct[1] - g[1] * ct[0]))
        else:
            out[EXTERNAL_FORCE] = _NAN
            out[EXTERNAL_TORQUE] = _NAN
        # The FRI's unbalanced moment: its reaction moved to the nearest sole point B.
        if math.isnan(p[FRI, 0]) or count < 3:
            out[FRI_MOMENT] = _NAN
        elif margins[i, FRI] >= 0.0:
            out[FRI_MOMENT] = 0.0
        else:
            bx = p[FRI, 0] + vectors[i, FRI, 0] - w[6]
            by = p[FRI, 1] + vectors[i, FRI, 1] - w[7]
            bz = hs - w[8]
            out[FRI_MOMENT, 0] = _finite(fri_moment[0] - (by * fri_force[2] - bz * fri_force[1]))
            out[FRI_MOMENT, 1] = _finite(fri_moment[1] - (bz * fri_force[0] - bx * fri_force[2]))
            out[FRI_MOMENT, 2] = 0.0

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


# ----------------------------------------------------------------------- measured row
@njit(cache=True)
def wrench_states(wrenches: np.ndarray, has_wrench: np.ndarray, max_force: float,
                  max_torque: float, states: np.ndarray) -> None:
    """Each contact's wrench state (:mod:`.flags` ``WRENCH_*``) into ``states`` (C,).

    A wrench (``has_wrench``; ``wrenches`` (C, 6) force and moment) with a NaN, an
    infinity, a force component beyond ``max_force`` or a moment component beyond
    ``max_torque`` is invalid: it is no longer counted in ``has_wrench``.
    """
    for k in range(len(states)):
        if not has_wrench[k]:
            states[k] = WRENCH_MISSING
            continue
        usable = True
        for j in range(6):
            usable = usable and abs(wrenches[k, j]) <= (max_force if j < 3 else max_torque)
        states[k] = WRENCH_OK if usable else WRENCH_INVALID
        has_wrench[k] = usable


@njit(cache=True)
def joint_vectors(position: np.ndarray, velocity: np.ndarray, message_index: np.ndarray,
                  idx_q: np.ndarray, idx_v: np.ndarray, unbounded: np.ndarray,
                  q: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """A ``JointState``'s positions and velocities into Pinocchio's ``q`` and ``v``, in place.

    Model joint ``j`` is the message's entry ``message_index[j]``: its angle goes to
    ``q[idx_q[j]]``, or ``(cos, sin)`` of it to ``q[idx_q[j]:idx_q[j] + 2]`` for a
    continuous joint, and its rate to ``v[idx_v[j]]``. An empty ``velocity`` leaves ``v``.

    Returns:
        The largest magnitude written into ``q`` and into ``v`` (0 for none), NaN when a
        NaN was.
    """
    largest_q = 0.0
    largest_v = 0.0
    for j in range(message_index.size):
        angle = position[message_index[j]]
        k = idx_q[j]
        if unbounded[j]:
            q[k] = math.cos(angle)
            q[k + 1] = math.sin(angle)
            largest_q = _largest(_largest(largest_q, q[k]), q[k + 1])
        else:
            q[k] = angle
            largest_q = _largest(largest_q, angle)
        if velocity.size:
            rate = velocity[message_index[j]]
            v[idx_v[j]] = rate
            largest_v = _largest(largest_v, rate)
    return largest_q, largest_v


@njit(cache=True)
def joint_angles(q: np.ndarray, idx_q: np.ndarray, unbounded: np.ndarray,
                 out: np.ndarray) -> None:
    """The model joints' angles from a configuration ``q`` into ``out`` (J,).

    The inverse of :func:`joint_vectors`' positions: ``q[idx_q[j]]``, or
    ``atan2(sin, cos)`` of a continuous joint's pair.
    """
    for j in range(idx_q.size):
        k = idx_q[j]
        out[j] = math.atan2(q[k + 1], q[k]) if unbounded[j] else q[k]


@njit(cache=True)
def _largest(largest: float, x: float) -> float:
    """``max(largest, |x|)``, NaN once either is."""
    if math.isnan(largest) or math.isnan(x):
        return _NAN
    return max(largest, abs(x))


@njit(cache=True)
def odometry_values(position: np.ndarray, orientation: np.ndarray, linear: np.ndarray,
                    angular: np.ndarray, limit: float, out: np.ndarray) -> tuple[int, float]:
    """Check an odometry message's values and gather them, quaternion normalised.

    ``out`` (13,) receives the position, the quaternion ``(x, y, z, w) / |q|`` and the
    twist (linear, angular) when the values are usable.

    Returns:
        ``(status, |q|)``: status 0 usable, 1 NaN or Inf, 2 a value beyond ``limit`` in
        magnitude, 3 ``|q|`` further than 1e-3 from 1.
    """
    finite = True
    largest = 0.0
    for part, start in ((position, 0), (orientation, 3), (linear, 7), (angular, 10)):
        for j in range(part.size):
            x = part[j]
            out[start + j] = x
            finite = finite and math.isfinite(x)
            largest = max(largest, abs(x))
    if not finite:
        return 1, _NAN
    if largest > limit:
        return 2, _NAN
    x, y, z, w = out[3], out[4], out[5], out[6]
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > 1e-3:
        return 3, norm
    for j in range(3, 7):
        out[j] = out[j] / norm
    return 0, norm


@njit(cache=True)
def first_order_step(x: np.ndarray, dt: float, tau: float, last: np.ndarray,
                     estimate: np.ndarray, differentiate: bool) -> None:
    """One step ``dt > 0`` of :mod:`.filters`' first-order filters, in place.

    ``alpha = dt / (tau + dt)``; the input ``u`` is the backward difference
    ``(x - last) / dt`` (``differentiate``) or the mean ``(x + last) / 2``; then
    ``estimate += alpha (u - estimate)`` and ``last = x``. Element by element, the
    operations of the numpy expressions it replaced, so the same bits.
    """
    alpha = dt / (tau + dt)
    for j in range(x.size):
        u = (x[j] - last[j]) / dt if differentiate else 0.5 * (x[j] + last[j])
        estimate[j] = estimate[j] + alpha * (u - estimate[j])
        last[j] = x[j]


@njit(cache=True)
def differentiate_step(x: np.ndarray, dt: float, tau: float, last: np.ndarray,
                       estimate: np.ndarray, stage: int) -> int:
    """One sample ``x``, ``dt`` [s] after the previous, into :class:`.filters.Differentiator`.

    ``stage``: 0 nothing seen, 1 one sample seen (in ``last``), 2 the estimate is known
    (in ``estimate``). The first difference is the plain backward difference, later ones
    go through :func:`first_order_step`; ``dt <= 0`` (a duplicate stamp) changes nothing.

    Returns:
        The new stage.
    """
    if stage == 0:
        for j in range(x.size):
            last[j] = x[j]
        return 1
    if dt <= 0.0:
        return stage
    if stage == 1:
        for j in range(x.size):
            estimate[j] = (x[j] - last[j]) / dt
            last[j] = x[j]
        return 2
    first_order_step(x, dt, tau, last, estimate, True)
    return 2


@njit(cache=True)
def low_pass_step(x: np.ndarray, dt: float, tau: float, last: np.ndarray,
                  estimate: np.ndarray, stage: int) -> int:
    """One sample into :class:`.filters.MatchedLowPass` (``stage`` 0: none seen yet, 1).

    The first sample is the estimate; later ones with ``dt > 0`` go through
    :func:`first_order_step`. Returns the new stage.
    """
    if stage == 0:
        for j in range(x.size):
            last[j] = x[j]
            estimate[j] = x[j]
        return 1
    if dt > 0.0:
        first_order_step(x, dt, tau, last, estimate, False)
    return 1


@njit(cache=True)
def _rotation_of_quaternion(x: float, y: float, z: float, w: float, out: np.ndarray) -> None:
    """The rotation matrix of the unit quaternion ``(x, y, z, w)`` into ``out`` (3, 3).

    Eigen's ``Quaternion::toRotationMatrix`` term for term (Pinocchio's ``XYZQUATToSE3``).
    """
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    out[0, 0] = 1.0 - (tyy + tzz)
    out[0, 1] = txy - twz
    out[0, 2] = txz + twy
    out[1, 0] = txy + twz
    out[1, 1] = 1.0 - (txx + tzz)
    out[1, 2] = tyz - twx
    out[2, 0] = txz - twy
    out[2, 1] = tyz + twx
    out[2, 2] = 1.0 - (txx + tyy)


@njit(cache=True)
def quaternion_of_rotation(m: np.ndarray, out: np.ndarray) -> None:
    """The unit quaternion ``(x, y, z, w)`` of the rotation ``m`` (3, 3) into ``out`` (4,).

    Eigen's algorithm (``Quaternion(Matrix3)``: Pinocchio's ``SE3ToXYZQUAT``,
    ``pin.Quaternion(R)``), operation for operation, so the same numbers and sign:
    ``w > 0`` for rotations of less than 120 degrees (positive trace), else the
    component of the largest diagonal entry is positive.
    """
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        t = math.sqrt(trace + 1.0)
        out[3] = 0.5 * t
        t = 0.5 / t
        out[0] = (m[2, 1] - m[1, 2]) * t
        out[1] = (m[0, 2] - m[2, 0]) * t
        out[2] = (m[1, 0] - m[0, 1]) * t
        return
    i = 0
    if m[1, 1] > m[0, 0]:
        i = 1
    if m[2, 2] > m[i, i]:
        i = 2
    j = (i + 1) % 3
    k = (j + 1) % 3
    t = math.sqrt(m[i, i] - m[j, j] - m[k, k] + 1.0)
    out[i] = 0.5 * t
    t = 0.5 / t
    out[3] = (m[k, j] - m[j, k]) * t
    out[j] = (m[j, i] + m[i, j]) * t
    out[k] = (m[k, i] + m[i, k]) * t


@njit(cache=True)
def quaternions_of_rotations(rotations: np.ndarray, out: np.ndarray) -> None:
    """:func:`quaternion_of_rotation` of each of ``rotations`` (n, 3, 3) into ``out`` (n, 4)."""
    for k in range(rotations.shape[0]):
        quaternion_of_rotation(rotations[k], out[k])


@njit(cache=True)
def advance_pose(pose: np.ndarray, twist: np.ndarray, dt: float, out: np.ndarray) -> None:
    """``oMr · exp6(twist dt)`` of the pose ``(p, quaternion x y z w)`` (7,) into ``out``.

    ``twist`` (6,): linear then angular velocity in the moving frame's axes (a body
    twist, Pinocchio's free-flyer ``v``), constant over ``dt`` [s]. With ``(u, w)`` the
    twist times ``dt`` and ``theta = |w|``, SE(3)'s exponential is
    ``R = I + A [w] + B [w]^2`` and ``t = (I + B [w] + C [w]^2) u`` with
    ``A = sin(theta) / theta``, ``B = (1 - cos(theta)) / theta^2``,
    ``C = (theta - sin(theta)) / theta^3`` (their Taylor series below 1e-2 rad, where the
    closed forms lose digits); then ``p' = p + R_0 t``, ``R' = R_0 R``.
    ``test_monitor_kernels.py`` compares it with Pinocchio's ``exp6``.
    """
    u0, u1, u2 = twist[0] * dt, twist[1] * dt, twist[2] * dt
    w0, w1, w2 = twist[3] * dt, twist[4] * dt, twist[5] * dt
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    if t2 < 1e-4:
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
        b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0)
        c = 1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0)
    else:
        theta = math.sqrt(t2)
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / t2
        c = (theta - math.sin(theta)) / (t2 * theta)
    # [w] u, [w]^2 u and the rotation of the increment.
    wu0, wu1, wu2 = w1 * u2 - w2 * u1, w2 * u0 - w0 * u2, w0 * u1 - w1 * u0
    wwu0, wwu1, wwu2 = w1 * wu2 - w2 * wu1, w2 * wu0 - w0 * wu2, w0 * wu1 - w1 * wu0
    step = np.empty(3)
    step[0] = u0 + b * wu0 + c * wwu0
    step[1] = u1 + b * wu1 + c * wwu1
    step[2] = u2 + b * wu2 + c * wwu2
    w = np.empty(3)
    w[0], w[1], w[2] = w0, w1, w2
    increment = np.empty((3, 3))
    for r in range(3):
        for col in range(3):
            increment[r, col] = b * (w[r] * w[col] - (t2 if r == col else 0.0))
    increment[0, 0] += 1.0
    increment[1, 1] += 1.0
    increment[2, 2] += 1.0
    increment[0, 1] -= a * w2
    increment[0, 2] += a * w1
    increment[1, 0] += a * w2
    increment[1, 2] -= a * w0
    increment[2, 0] -= a * w1
    increment[2, 1] += a * w0
    start = np.empty((3, 3))
    _rotation_of_quaternion(pose[3], pose[4], pose[5], pose[6], start)
    for r in range(3):
        out[r] = pose[r] + start[r, 0] * step[0] + start[r, 1] * step[1] + start[r, 2] * step[2]
    rotation = np.empty((3, 3))  # R_0 R, without BLAS (see .jit)
    for r in range(3):
        for col in range(3):
            rotation[r, col] = (start[r, 0] * increment[0, col] + start[r, 1] * increment[1, col]
                                + start[r, 2] * increment[2, col])
    quaternion_of_rotation(rotation, out[3:])


@njit(cache=True)
def odometry_at(odometry_stamp: int, pose: np.ndarray, twist: np.ndarray, stamp: int,
                timeout_ns: int, tau: float, last: np.ndarray, estimate: np.ndarray,
                stage: int, status: np.ndarray, jerk: np.ndarray, q: np.ndarray,
                v: np.ndarray, a: np.ndarray) -> tuple[int, bool]:
    """The root at ``stamp`` from an odometry message (:class:`.base_state.OdometryBase`).

    The message: its stamp, the root's ``pose`` (7,) and body ``twist`` (6,) there
    (:func:`.base_state.odometry_to_base`). A message newer than the last one used
    updates the twist's derivative (a :func:`differentiate_step` on the messages' own
    stamps, state ``last``, ``estimate``, ``stage``; restarted after a gap longer than
    ``timeout_ns`` or a step back) and, from the change of that derivative, the jerk.
    ``status`` (3,) int64: the last message's stamp, whether there was one, whether
    ``jerk`` (6,) is known. Then, with ``dt = stamp - odometry_stamp`` and the
    acceleration ``acc`` (the estimate), the base is advanced to ``stamp``:
    ``a = acc + jerk dt``, ``v = twist + acc dt + jerk dt^2 / 2`` and the pose by the mean
    twist of the interval, ``twist + acc dt / 2 + jerk dt^2 / 6`` (:func:`advance_pose`);
    without a jerk its terms are left out, without an acceleration the twist is held.

    Returns:
        ``(stage, whether the acceleration is known)``; ``q`` (7,), ``v`` (6,) and ``a``
        (6,, only if known) receive the root's configuration, twist and acceleration.
    """
    if status[1] == 0 or odometry_stamp != status[0]:
        dt = 0.0
        if status[1] != 0 and 0 < odometry_stamp - status[0] <= timeout_ns:
            dt = (odometry_stamp - status[0]) * 1e-9
        else:
            stage = 0  # the first message, a gap or a step back: start again
        previous_known = stage == 2
        previous = estimate.copy()
        stage = differentiate_step(twist, dt, tau, last, estimate, stage)
        status[2] = previous_known and stage == 2 and dt > 0.0
        if status[2]:
            for j in range(6):
                jerk[j] = (estimate[j] - previous[j]) / dt
        status[0] = odometry_stamp
        status[1] = 1
    known = stage == 2
    if stamp == odometry_stamp:
        q[:] = pose
        v[:] = twist
        if known:
            a[:] = estimate
        return stage, known
    dt = (stamp - odometry_stamp) * 1e-9
    mean = np.empty(6)
    for j in range(6):
        if not known:
            mean[j] = twist[j]
            v[j] = twist[j]
        elif status[2] == 0:
            mean[j] = twist[j] + (0.5 * dt) * estimate[j]
            v[j] = twist[j] + dt * estimate[j]
            a[j] = estimate[j]
        else:
            mean[j] = twist[j] + (0.5 * dt) * estimate[j] + (dt * dt / 6.0) * jerk[j]
            v[j] = twist[j] + dt * estimate[j] + (0.5 * dt * dt) * jerk[j]
            a[j] = estimate[j] + dt * jerk[j]
    advance_pose(pose, mean, dt, q)
    return stage, known


@njit(cache=True)
def normal_forces(placements: np.ndarray, wrenches: np.ndarray, has_wrench: np.ndarray,
                  out: np.ndarray) -> np.ndarray:
    """Each contact's normal force: its force along its sole frame's z axis [N].

    ``(R_S^T R_W f)_z = z_S . (R_W f)``, with ``z_S`` the sole's z axis (the third column
    of ``R_S``), in scalar loops (no array made per contact: the node calls this at every
    sample); NaN without a wrench. Arguments as :func:`contacts_row`'s; ``out`` (C,)
    receives the forces and is returned.
    """
    for k in range(len(out)):
        if not has_wrench[k]:
            out[k] = _NAN
            continue
        total = 0.0
        for j in range(3):
            world = 0.0  # (R_W f)_j
            for m in range(3):
                world += placements[0, k, j, m] * wrenches[k, m]
            total += placements[1, k, j, 2] * world
        out[k] = total
    return out


@njit(cache=True)
def contact_states(placements: np.ndarray, wrenches: np.ndarray, has_wrench: np.ndarray,
                   thresholds: np.ndarray, releases: np.ndarray, support: np.ndarray,
                   state: np.ndarray, normal_force: np.ndarray, reported: np.ndarray) -> bool:
    """Each contact's state from its normal force, with hysteresis, in place.

    A contact becomes active when its normal force (:func:`normal_forces`, into
    ``normal_force``) exceeds ``thresholds[k]`` and is released when it falls below
    ``releases[k]`` [N]. ``state`` (C,) holds the hysteresis: a contact without a usable
    wrench keeps its state, for when wrenches come back, but is not ``reported`` active
    (its state is not known now).

    Returns:
        Whether a support contact's state is unknown (it has no usable wrench).
    """
    normal_forces(placements, wrenches, has_wrench, normal_force)
    unknown = False
    for k in range(state.size):
        if not has_wrench[k]:
            reported[k] = False
            unknown = unknown or support[k]
            continue
        if state[k]:
            state[k] = normal_force[k] >= releases[k]
        else:
            state[k] = normal_force[k] > thresholds[k]
        reported[k] = state[k]
    return unknown


@njit(cache=True)
def measured_row(i: int, stamp: int, flags: int, q: np.ndarray, reported: np.ndarray,
                 states: np.ndarray, com: np.ndarray, hg: np.ndarray, dhg: np.ndarray,
                 mass: float, velocity_known: bool, acceleration_known: bool,
                 placements: np.ndarray, wrenches: np.ndarray, has_wrench: np.ndarray,
                 support: np.ndarray, soles: np.ndarray, sole_sizes: np.ndarray,
                 in_polygon: np.ndarray, batch_stamp: np.ndarray, batch_q: np.ndarray,
                 batch_flags: np.ndarray, batch_active: np.ndarray,
                 batch_states: np.ndarray, batch_com: np.ndarray,
                 batch_com_velocity: np.ndarray, batch_hg: np.ndarray,
                 batch_dhg: np.ndarray, fri_wrench: np.ndarray, force: np.ndarray,
                 torque: np.ndarray, origin: np.ndarray, contact_total: np.ndarray,
                 plane_point: np.ndarray, plane_normal: np.ndarray, sole_xy: np.ndarray,
                 sole_count: np.ndarray, single_sole: np.ndarray) -> tuple[int, bool]:
    """Row ``i`` of a measured batch: state, centroidal values, then the contacts.

    The contacts' part is :func:`contacts_row`.
    ``hg`` (6,) is the centroidal momentum ``(m v_G, H_G)`` (Pinocchio's ``data.hg``),
    ``dhg`` (6,) its rate ``(m a_G, Hdot_G)``; the CoM velocity is ``m v_G / m``. Without
    known velocities ``H_G`` and ``v_G`` are NaN, without known accelerations the rate.
    ``reported``: the contacts active; ``states``: their wrench states.

    A contact's sole is in the polygon (``in_polygon`` (C,), written) when it is
    ``reported`` active and a support contact, and no support contact's state is unknown
    (``CONTACT_UNKNOWN`` in ``flags``). The row's FRI wrench is left NaN (the caller
    computes it for a single support with known accelerations).

    Returns:
        ``(soles in the polygon, whether the contacts' summed wrench is finite)``.
    """
    batch_stamp[i] = stamp
    batch_q[i] = q
    batch_flags[i] = flags
    batch_active[i] = reported
    batch_states[i] = states
    batch_com[i] = com
    for j in range(3):
        batch_hg[i, j] = hg[3 + j] if velocity_known else _NAN
        batch_com_velocity[i, j] = hg[j] / mass if velocity_known else _NAN
    for j in range(6):
        batch_dhg[i, j] = dhg[j] if acceleration_known else _NAN
    known = (flags & CONTACT_UNKNOWN) == 0
    for k in range(in_polygon.size):
        in_polygon[k] = known and reported[k] and support[k]
    supporting = contacts_row(i, placements, wrenches, has_wrench, in_polygon, soles,
                              sole_sizes, force, torque, origin, contact_total, plane_point,
                              plane_normal, sole_xy, sole_count, single_sole)
    fri_wrench[i] = _NAN
    finite = True
    for j in range(6):
        finite = finite and math.isfinite(contact_total[i, j])
    return supporting, finite


@njit(cache=True)
def contacts_row(i: int, placements: np.ndarray, wrenches: np.ndarray,
                 has_wrench: np.ndarray, in_polygon: np.ndarray, soles: np.ndarray,
                 sole_sizes: np.ndarray, force: np.ndarray, torque: np.ndarray,
                 origin: np.ndarray, contact_total: np.ndarray,
                 plane_point: np.ndarray, plane_normal: np.ndarray, sole_xy: np.ndarray,
                 sole_count: np.ndarray, single_sole: np.ndarray) -> int:
    """Row ``i`` of a measured batch: each contact's wrench and planes in the world, soles.

    Per contact ``k`` with a wrench, from the placements of its wrench frame ``W`` and its
    sole frame ``S`` in the world: the force ``R_W f`` and the moment ``R_W tau`` (about
    the origin of ``W``) in world axes, the origin of ``W``, the sole plane's point (the
    origin of ``S``) and normal (the z axis of ``S``); without one, all NaN. Then the sum
    of every contact's force and moment about the world origin (``sum p_W x f + tau``),
    and the vertices of the soles in the polygon (their x, y in the world, one sole after
    the other; ``single_sole``: a single sole, upright, so its vertices are one ordered
    polygon).

    Scalar loops, no array made per contact (the node calls this at every sample);
    ``test_monitor_kernels.py`` compares the rows with numpy's products.

    Args:
        i: The row.
        placements: (2, C, 4, 4) per contact the homogeneous placement of ``W`` [0] and
            ``S`` [1] in the world [m].
        wrenches: (C, 6) force [N] and moment [N m] in ``W`` axes.
        has_wrench: (C,) whether the contact has a usable wrench.
        in_polygon: (C,) whether its sole counts in the support polygon.
        soles: (C, 2, M) sole vertices in ``S`` (x row, y row; padded) [m].
        sole_sizes: (C,) vertices of each sole.
        force: The batch's (n, C, 3) world forces, written in row ``i`` [N].
        torque: (n, C, 3) world moments about the wrench frames' origins [N m].
        origin: (n, C, 3) wrench frame origins [m].
        contact_total: (n, 6) summed force and moment about the world origin.
        plane_point: (n, C, 3) sole frame origins [m].
        plane_normal: (n, C, 3) sole normals.
        sole_xy: (n, V, 2) the polygon's sole vertices [m].
        sole_count: (n,) how many.
        single_sole: (n,) one upright sole.

    Returns:
        The number of soles in the polygon.
    """
    c = wrenches.shape[0]
    for k in range(c):
        if not has_wrench[k]:
            force[i, k] = _NAN
            torque[i, k] = _NAN
            origin[i, k] = _NAN
            plane_point[i, k] = _NAN
            plane_normal[i, k] = _NAN
            continue
        for j in range(3):
            f = 0.0
            t = 0.0
            for m in range(3):
                r = placements[0, k, j, m]
                f += r * wrenches[k, m]
                t += r * wrenches[k, 3 + m]
            force[i, k, j] = f
            torque[i, k, j] = t
            origin[i, k, j] = placements[0, k, j, 3]
            plane_point[i, k, j] = placements[1, k, j, 3]
            plane_normal[i, k, j] = placements[1, k, j, 2]
    # The sums from 0.0, contact after contact.
    f, o, t = force[i], origin[i], torque[i]
    total = contact_total[i]
    for j in range(3):
        s = 0.0
        for k in range(c):
            s = s + f[k, j]
        total[j] = s
    for j in range(3):
        a, b = (j + 1) % 3, (j + 2) % 3
        moment = 0.0
        s = 0.0
        for k in range(c):
            moment = moment + (o[k, a] * f[k, b] - o[k, b] * f[k, a])
            s = s + t[k, j]
        total[3 + j] = moment + s
    count = 0
    supporting = 0
    upright = True
    for k in range(c):
        if not in_polygon[k]:
            continue
        m = sole_sizes[k]
        sole = placements[1, k]
        for v in range(m):  # R_S[:2, :2] (x, y) + p_S[:2]
            x, y = soles[k, 0, v], soles[k, 1, v]
            sole_xy[i, count + v, 0] = sole[0, 0] * x + sole[0, 1] * y + sole[0, 3]
            sole_xy[i, count + v, 1] = sole[1, 0] * x + sole[1, 1] * y + sole[1, 3]
        upright = upright and placements[1, k, 2, 2] > 0.0
        count += m
        supporting += 1
    sole_count[i] = count
    single_sole[i] = supporting == 1 and upright
    return supporting


# ----------------------------------------------------------------------- staged rows
#: A staged row's restart: none, a time jump (every filter and contact state), a gap in
#: the joint states (the joints' and the contacts' filters).
RESTART_NONE, RESTART_JUMP, RESTART_GAP = 0, 1, 2


@njit(cache=True)
def base_rows(n: int, stamps: np.ndarray, restarts: np.ndarray, dts: np.ndarray,
              use_message: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray,
              velocity_known: np.ndarray, acceleration_known: np.ndarray,
              idx_q: np.ndarray, idx_v: np.ndarray, unbounded: np.ndarray,
              odometry_stamps: np.ndarray, odometry: np.ndarray, timeout_ns: int,
              tau: float, stages: np.ndarray, velocity_last: np.ndarray,
              velocity_estimate: np.ndarray, acceleration_last: np.ndarray,
              acceleration_estimate: np.ndarray, odometry_last: np.ndarray,
              odometry_estimate: np.ndarray, odometry_status: np.ndarray,
              odometry_jerk: np.ndarray, wrenches: np.ndarray, has_wrench: np.ndarray,
              max_force: float, max_torque: float, wrench_state: np.ndarray) -> None:
    """The motion of ``n`` staged rows with odometry, in order: ``q``, ``v`` and ``a``.

    Per row, what :meth:`.monitor.StabilityMonitor.measure` does after its checks: the
    restart (``restarts``, ``RESTART_*``), the joint velocities (the message's in ``v``,
    or the positions differentiated, :func:`differentiate_step`), the base from the
    odometry message (:func:`odometry_at`; ``odometry`` (n, 13) its converted pose and
    twist), the accelerations (the joint velocities differentiated; the base's from
    the odometry), and the wrenches' states (:func:`wrench_states`). ``stages`` (3,):
    the stages of the velocity, acceleration and odometry differentiators, whose states
    follow. ``velocity_known``/``acceleration_known`` (n,) are written.
    """
    angles = np.empty(idx_q.size)
    base_acceleration = np.empty(6)
    for i in range(n):
        if restarts[i] != RESTART_NONE:
            stages[0] = 0
            stages[1] = 0
            if restarts[i] == RESTART_JUMP:
                stages[2] = 0
                odometry_status[:] = 0
        dt = dts[i]
        known = True
        row_v = v[i]
        if not use_message[i]:
            joint_angles(q[i], idx_q, unbounded, angles)
            stages[0] = differentiate_step(angles, dt, tau, velocity_last, velocity_estimate,
                                           stages[0])
            known = stages[0] == 2
            for j in range(idx_v.size):
                row_v[idx_v[j]] = velocity_estimate[j] if known else 0.0
        stages[2], base_known = odometry_at(
            odometry_stamps[i], odometry[i, :7], odometry[i, 7:], stamps[i], timeout_ns, tau,
            odometry_last, odometry_estimate, stages[2], odometry_status, odometry_jerk,
            q[i, :7], row_v[:6], base_acceleration)
        velocity_known[i] = known
        acceleration_known[i] = False
        if known:
            stages[1] = differentiate_step(row_v[6:], dt, tau, acceleration_last,
                                           acceleration_estimate, stages[1])
            if stages[1] == 2 and base_known:
                a[i, :6] = base_acceleration
                a[i, 6:] = acceleration_estimate
                acceleration_known[i] = True
        wrench_states(wrenches[i], has_wrench[i], max_force, max_torque, wrench_state[i])


@njit(cache=True)
def compose_placement(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """The homogeneous product ``a b`` of two rigid placements (4, 4) into ``out``.

    The bottom rows are ``(0, 0, 0, 1)``: the rotation ``R_a R_b``, the translation
    ``R_a p_b + p_a``.
    """
    for r in range(3):
        for col in range(4):
            x = a[r, 0] * b[0, col] + a[r, 1] * b[1, col] + a[r, 2] * b[2, col]
            out[r, col] = x + a[r, 3] if col == 3 else x
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def contact_rows(n: int, wrench_frames: np.ndarray, on_sole: np.ndarray,
                 in_sole: np.ndarray, rows: np.ndarray, stamps: np.ndarray,
                 restarts: np.ndarray,
                 dts: np.ndarray, flags: np.ndarray, q: np.ndarray,
                 velocity_known: np.ndarray, acceleration_known: np.ndarray,
                 com: np.ndarray, hg: np.ndarray, dhg: np.ndarray, placements: np.ndarray,
                 wrenches: np.ndarray, has_wrench: np.ndarray, wrench_state: np.ndarray,
                 thresholds: np.ndarray, releases: np.ndarray, support: np.ndarray,
                 contact_state: np.ndarray, mass: float, soles: np.ndarray,
                 sole_sizes: np.ndarray, tau: float, filter_stage: int,
                 filter_last: np.ndarray, filter_estimate: np.ndarray, stance: np.ndarray,
                 batch_stamp: np.ndarray, batch_q: np.ndarray, batch_flags: np.ndarray,
                 batch_active: np.ndarray, batch_states: np.ndarray, batch_com: np.ndarray,
                 batch_com_velocity: np.ndarray, batch_hg: np.ndarray,
                 batch_dhg: np.ndarray, fri_wrench: np.ndarray, force: np.ndarray,
                 torque: np.ndarray, origin: np.ndarray, contact_total: np.ndarray,
                 plane_point: np.ndarray, plane_normal: np.ndarray, sole_xy: np.ndarray,
                 sole_count: np.ndarray, single_sole: np.ndarray) -> int:
    """The contacts and rows of ``n`` staged rows, in order, into batch rows ``rows``.

    Per row, after Pinocchio placed its frames (``placements`` (n, 2, C, 4, 4)) and gave
    its centroidal values (``com``, ``hg``, ``dhg``): the placement of each wrench frame
    on its sole's body (``on_sole[k, frame]``, ``wrench_frames`` (n, C)), composed from
    the sole's as ``oMW = oMS SMW`` (``in_sole`` (C, F, 4, 4): ``SMW``); the restart,
    contact detection
    (:func:`contact_states`, hysteresis in ``contact_state``), the row
    (:func:`measured_row`) and the contacts' summed wrench through the matched low-pass
    (:func:`low_pass_step`; state ``filter_*``, restarted when the sum is not finite).
    ``stance`` (n,) receives the one support sole of a row whose FRI is to be
    reconstructed (a single support with known accelerations), else -1.

    Returns:
        The low-pass's stage.
    """
    c = contact_state.size
    normal_force = np.empty(c)
    reported = np.zeros(c, dtype=np.bool_)
    in_polygon = np.zeros(c, dtype=np.bool_)
    for i in range(n):
        for k in range(c):
            frame = wrench_frames[i, k]
            if has_wrench[i, k] and on_sole[k, frame]:
                compose_placement(placements[i, 1, k], in_sole[k, frame],
                                  placements[i, 0, k])
        if restarts[i] != RESTART_NONE:
            filter_stage = 0
            if restarts[i] == RESTART_JUMP:
                contact_state[:] = False
        unknown = contact_states(placements[i], wrenches[i], has_wrench[i], thresholds,
                                 releases, support, contact_state, normal_force, reported)
        row_flags = flags[i]
        if unknown:
            row_flags |= CONTACT_UNKNOWN
        if not acceleration_known[i]:
            row_flags |= ACCELERATION_UNKNOWN
        r = rows[i]
        supporting, finite = measured_row(
            r, stamps[i], row_flags, q[i], reported, wrench_state[i], com[i], hg[i], dhg[i],
            mass, velocity_known[i], acceleration_known[i], placements[i], wrenches[i],
            has_wrench[i], support, soles, sole_sizes, in_polygon, batch_stamp, batch_q,
            batch_flags, batch_active, batch_states, batch_com, batch_com_velocity,
            batch_hg, batch_dhg, fri_wrench, force, torque, origin, contact_total,
            plane_point, plane_normal, sole_xy, sole_count, single_sole)
        if finite:
            filter_stage = low_pass_step(contact_total[r], dts[i], tau, filter_last,
                                         filter_estimate, filter_stage)
            contact_total[r] = filter_estimate
        else:
            filter_stage = 0
        stance[i] = -1
        if supporting == 1 and acceleration_known[i]:
            for k in range(c):
                if in_polygon[k]:
                    stance[i] = k
    return filter_stage


@njit(cache=True)
def _motion_to_base(rotation: np.ndarray, position: np.ndarray, m: np.ndarray,
                    out: np.ndarray) -> None:
    """``Ad(bMf) m``: a spatial motion ``m`` (linear, angular) in ``f`` into base axes.

    ``bMf = (rotation, position)``: ``w_b = R w``, ``v_b = R v + p x w_b``.
    """
    for r in range(3):
        out[3 + r] = rotation[r, 0] * m[3] + rotation[r, 1] * m[4] + rotation[r, 2] * m[5]
        out[r] = rotation[r, 0] * m[0] + rotation[r, 1] * m[1] + rotation[r, 2] * m[2]
    w = out[3:]
    out[0] += position[1] * w[2] - position[2] * w[1]
    out[1] += position[2] * w[0] - position[0] * w[2]
    out[2] += position[0] * w[1] - position[1] * w[0]


@njit(cache=True)
def stance_fixed_rows(n: int, stance: np.ndarray, q: np.ndarray, v: np.ndarray,
                      a: np.ndarray, placements: np.ndarray, sole_motion: np.ndarray,
                      out_v: np.ndarray, out_a: np.ndarray) -> None:
    """The motion with the stance sole held at rest, from the measured one, per row.

    For the rows with a stance sole (``stance[i] = k >= 0``): ``q``, ``v``, ``a`` (n, ·)
    Pinocchio's configuration, velocity and acceleration of the measured motion (a free
    flyer root: ``q[:7]`` its placement, ``v[:6]``, ``a[:6]`` its body twist and its
    derivative); ``placements[i, 1, k]`` the sole frame ``f`` in the world (4, 4), for
    ``q[i]``; ``sole_motion[i]`` (2, 6) its twist ``nu_f`` and spatial acceleration
    ``alpha_f`` in its own axes (Pinocchio's LOCAL) from a kinematics pass with these
    same ``q[i], v[i], a[i]``. Into ``out_v``, ``out_a``: the same joint motion with the
    base motion that keeps ``f`` at rest. ``q[i, 3:7]`` must be a unit quaternion (the
    base rotation is inverted by its transpose; the monitor's are normalised).

    Derivation (as :func:`.fixed_frame_motion`'s, spatial vectors in ``f``, ``X = Ad(fMb)``):
    ``nu_f = X v_b + nu_r`` and ``alpha_f = X a_b + (X v_b) x nu_r + c_r``, where
    ``nu_r``, ``c_r`` are the sole's motion from the joints alone (the base at rest). The
    motion keeping the sole at rest has ``v_b' = -X^-1 nu_r = v_b - X^-1 nu_f`` and
    ``a_b' = -X^-1 c_r = a_b - X^-1 alpha_f + X^-1((X v_b) x nu_r)``; ``X^-1`` is a Lie
    algebra map, so the last term is ``v_b x X^-1 nu_r = v_b x (X^-1 nu_f - v_b)
    = v_b x X^-1 nu_f``. ``X^-1 = Ad(bMf)``, ``bMf = oMb^-1 oMf``, ``oMb`` from ``q[:7]``.
    So the sole's motion in the measured motion gives the stance-fixed base, without
    building the base-at-rest motion; ``v_b`` and ``a_b`` cancel (the result depends on
    the joint motion alone, as it must), up to round-off growing with the base speed
    squared (1e-11 at 2 m/s, 6e-9 at 1000). Tested against :func:`.fixed_frame_motion`;
    an outside review also against the frame-Jacobian solution of ``J v = 0``,
    ``J a + Jdot v = 0`` (within 2.4e-11) and the FRI wrench against RNEA's.
    """
    base = np.empty((3, 3))
    rotation = np.empty((3, 3))
    position = np.empty(3)
    nu = np.empty(6)
    alpha = np.empty(6)
    for i in range(n):
        k = stance[i]
        if k < 0:
            continue
        _rotation_of_quaternion(q[i, 3], q[i, 4], q[i, 5], q[i, 6], base)
        sole = placements[i, 1, k]
        for r in range(3):
            position[r] = 0.0
            for j in range(3):
                position[r] += base[j, r] * (sole[j, 3] - q[i, j])
                s = 0.0
                for m in range(3):
                    s += base[m, r] * sole[m, j]
                rotation[r, j] = s
        _motion_to_base(rotation, position, sole_motion[i, 0], nu)
        _motion_to_base(rotation, position, sole_motion[i, 1], alpha)
        out_v[i] = v[i]
        out_a[i] = a[i]
        vb, wb = v[i, :3], v[i, 3:6]
        for r in range(3):
            s, t = (r + 1) % 3, (r + 2) % 3
            # (v_b, w_b) x (nu, w_nu) = (w_b x nu + v_b x w_nu, w_b x w_nu)
            cross_linear = ((wb[s] * nu[t] - wb[t] * nu[s])
                            + (vb[s] * nu[3 + t] - vb[t] * nu[3 + s]))
            cross_angular = wb[s] * nu[3 + t] - wb[t] * nu[3 + s]
            out_v[i, r] = v[i, r] - nu[r]
            out_v[i, 3 + r] = v[i, 3 + r] - nu[3 + r]
            out_a[i, r] = a[i, r] - alpha[r] + cross_linear
            out_a[i, 3 + r] = a[i, 3 + r] - alpha[3 + r] + cross_angular
