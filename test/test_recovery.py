"""Recovery strategies substituted back into their equations (hypothesis property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import kernel_calls as physics
from kernel_calls import convex_hull, most_violated_edge, signed_margins

vec = arrays(np.float64, (3,), elements=st.floats(-50.0, 50.0, width=64))


@settings(max_examples=300, deadline=None)
@given(vec, vec)
def test_com_shift_zeroes_hgdot_up_to_residual(force: np.ndarray, hgdot: np.ndarray) -> None:
    assume(np.linalg.norm(force) > 1e-3)
    shift, residual = physics.com_shift(force, hgdot)
    # Eq. 12 with G' = G + GG': the new Hdot_G is Hdot_G - GG' × (R + Q).
    remaining = hgdot - np.cross(shift, force)
    assert np.isclose(np.linalg.norm(remaining), residual, rtol=1e-7, atol=1e-7)
    assert np.allclose(np.cross(remaining, force), 0.0, atol=1e-6 * (1 + np.abs(force).max()
                                                                     * np.abs(hgdot).max()))
    # Minimum norm: no component along the force.
    assert abs(shift @ force) < 1e-7 * (1 + np.linalg.norm(shift) * np.linalg.norm(force))


@settings(max_examples=300, deadline=None)
@given(vec, vec, st.floats(1.0, 100.0))
def test_com_acceleration_change_zeroes_hgdot(com_to_cop: np.ndarray, hgdot: np.ndarray,
                                              mass: float) -> None:
    assume(np.linalg.norm(com_to_cop) > 1e-2)
    change, residual = physics.com_acceleration_change(com_to_cop, hgdot, mass)
    # Eq. 13: Hdot_G = GP × (m a - m g - Q) + sigma + sum GS × Q is affine in a, so after
    # a -> a' it becomes Hdot_G + GP × m (a' - a).
    new_hgdot = hgdot + np.cross(com_to_cop, mass * change)
    assert np.isclose(np.linalg.norm(new_hgdot), residual, rtol=1e-6, atol=1e-6)
    # What remains is along GP (no acceleration change can act on it).
    assert np.allclose(np.cross(new_hgdot, com_to_cop), 0.0,
                       atol=1e-6 * (1 + np.abs(hgdot).max() * np.abs(com_to_cop).max()))


@settings(max_examples=300, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.6, 1.0),
       st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(100.0, 900.0))
def test_step_puts_the_zram_point_on_the_shifted_edge(gx: float, gy: float, gz: float,
                                                      rx: float, ry: float, rz: float) -> None:
    polygon = convex_hull(np.array([[0.15, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.15, -0.1]]))
    com = np.array([gx, gy, gz])
    force = np.array([rx * rz, ry * rz, rz])
    zram = physics.zram_point(com, force, 0.0)
    margin, _ = signed_margins(zram[None, :], polygon)
    step = physics.step_to_capture(zram, polygon, com, force, np.zeros(3), 0.0)
    if margin[0] >= 0.0:
        assert np.allclose(step, 0.0)
        return
    # The shifted polygon (edge JK moved by `step`) has the ZRAM point on its boundary line.
    j = most_violated_edge(zram, polygon)
    start = polygon[j] + step[:2]
    edge = polygon[(j + 1) % len(polygon)] - polygon[j]
    rel = zram - start
    assert abs(edge[0] * rel[1] - edge[1] * rel[0]) / np.linalg.norm(edge) < 1e-9
    # And the shift points away from the polygon (outward).
    assert step[:2] @ (zram - polygon.mean(axis=0)) > 0.0
    # With the GRF acting on that line at the ZRAM point, Hdot_G vanishes: GA ∥ R.
    ga = np.array([*zram, 0.0]) - com
    assert np.allclose(np.cross(ga, force), 0.0, atol=1e-9 * np.linalg.norm(force))


@settings(max_examples=200, deadline=None)
@given(vec, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))
def test_step_with_other_moments_zeroes_the_edge_component(sigma: np.ndarray, gx: float,
                                                           gy: float) -> None:
    polygon = convex_hull(np.array([[0.15, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.15, -0.1]]))
    com = np.array([gx + 0.5, gy, 0.8])  # far forward: the ZRAM point is outside
    force = np.array([0.0, 0.0, 500.0])
    zram = physics.zram_point(com, force, 0.0)
    step = physics.step_to_capture(zram, polygon, com, force, sigma, 0.0)
    j = most_violated_edge(zram, polygon)
    e = np.array([*(polygon[(j + 1) % 4] - polygon[j]), 0.0])
    e /= np.linalg.norm(e)
    j_new = np.array([*polygon[j], 0.0]) + step
    # Eq. 10 substituted back: e·(GJ' × R + sigma) = 0.
    assert abs(e @ (np.cross(j_new - com, force) + sigma)) < 1e-8 * (1 + np.abs(sigma).max())
