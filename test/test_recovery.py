"""Recovery strategies substituted back into their equations (hypothesis property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import kernel_calls as physics
from kernel_calls import paper_edge_shift, signed_margins
from stability_monitor.core import StabilityMonitor
from stability_monitor.core.criteria import Criteria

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


def _step_criteria(monitor: StabilityMonitor, com: np.ndarray, force: np.ndarray,
                   sole: np.ndarray) -> Criteria:
    """Criteria of one made-up instant: one foot on ``sole`` with the measured ``force``
    acting through the CoM (so its ZRAM point is where that line meets the ground), the
    other foot lifted."""
    batch = monitor.new_batch(1)
    batch.failed(0)
    batch.flags[0] = 0
    batch.active[0] = [True, False]
    batch.wrench_state[0] = [0, 0]
    batch.com[0], batch.com_velocity[0], batch.hg[0] = com, 0.0, 0.0
    batch.dhg[0] = np.nan
    batch.force[0], batch.torque[0], batch.origin[0] = [force, [0.0] * 3], 0.0, com
    batch.plane_point[0], batch.plane_normal[0] = 0.0, [0.0, 0.0, 1.0]  # the other lifted
    batch.sole_xy[0, :len(sole)] = sole
    batch.sole_count[0] = len(sole)
    batch.single_sole[0] = True
    return monitor.finish(batch)


SOLE = np.array([[0.14, 0.06], [-0.10, 0.06], [-0.10, -0.06], [0.14, -0.06]])


def test_moving_the_sole_by_the_step_puts_the_zram_point_on_it(
        monitor: StabilityMonitor) -> None:
    """Over a grid of ZRAM points around the sole, corners included: shifting the sole by
    the published step leaves the ZRAM point on its boundary (margin within 1 mm of 0);
    inside, the step is zero. Facing an edge, the step is the paper's edge shift."""
    com = np.array([0.0, 0.0, 0.8])
    checked = compared = 0
    for x in np.linspace(-0.4, 0.45, 35):
        for y in np.linspace(-0.35, 0.35, 29):
            force = np.array([x, y, -0.8]) * (-600.0 / 0.8)  # from G through (x, y, 0)
            criteria = _step_criteria(monitor, com, force, SOLE)
            zram = criteria.zram[0]
            assert np.allclose(zram, [x, y], atol=1e-9)
            step = criteria.step[0]
            margin, to_boundary = signed_margins(zram[None], SOLE)
            if margin[0] >= 0.0:
                assert np.array_equal(step, np.zeros(3))
                continue
            moved, _ = signed_margins(zram[None], SOLE + step[:2])
            assert -1e-3 <= moved[0] <= 1e-9, (x, y, moved)
            checked += 1
            # The nearest boundary point inside an edge (not a corner): the paper's shift.
            nearest = zram + to_boundary[0]
            at_corner = np.min(np.linalg.norm(SOLE - nearest, axis=1)) < 1e-9
            if not at_corner:
                paper = paper_edge_shift(zram, SOLE, com, force, np.zeros(3), 0.0)
                assert np.allclose(step, paper, atol=1e-9), (x, y)
                compared += 1
    assert checked > 300
    assert compared > 100
