"""The causal differentiator's lag and its matched low-pass's, measured; contact detection's
hysteresis."""

from __future__ import annotations

import numpy as np
import pytest

from stability_monitor.core import kernels
from stability_monitor.core.filters import Differentiator, MatchedLowPass


def _lag_on_sine(cutoff: float, rate: float, frequency: float) -> float:
    """Delay [s] of the estimate of d/dt sin(2 pi f t), from the phase of a fitted sinusoid."""
    dt = 1.0 / rate
    t = np.arange(0.0, 4.0, dt)
    x = np.sin(2 * np.pi * frequency * t)
    diff = Differentiator(cutoff)
    estimate = np.array([diff.update(np.array([xi]), dt if k else 0.0) for k, xi in
                         enumerate(x)][1:], dtype=object)
    est = np.array([e[0] for e in estimate])
    tt = t[1:]
    keep = tt > 1.0  # past the start-up transient
    w = 2 * np.pi * frequency
    basis = np.column_stack([np.cos(w * tt[keep]), np.sin(w * tt[keep])])
    (c, s), *_ = np.linalg.lstsq(basis, est[keep], rcond=None)
    phase = np.arctan2(s, c)  # est ~ A cos(w t - phase), truth is w cos(w t)
    return float(phase / w)


@pytest.mark.parametrize(('cutoff', 'rate'), [(50.0, 1000.0), (20.0, 1000.0), (50.0, 500.0)])
def test_lag_is_tau_plus_half_a_step(cutoff: float, rate: float) -> None:
    tau = 1.0 / (2 * np.pi * cutoff)
    lag = _lag_on_sine(cutoff, rate, frequency=1.0)
    assert lag == pytest.approx(tau + 0.5 / rate, rel=0.02)


def test_ramp_derivative_is_exact_after_settling() -> None:
    diff = Differentiator(50.0)
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, size=400))  # irregular sampling
    out = None
    for k, tk in enumerate(t):
        out = diff.update(np.array([3.0 * tk, -2.0 * tk]), tk - t[k - 1] if k else 0.0)
    assert out is not None
    assert np.allclose(out, [3.0, -2.0], atol=1e-9)


def test_duplicate_stamp_and_reset() -> None:
    diff = Differentiator(50.0)
    assert diff.update(np.array([0.0]), 0.0) is None
    first = diff.update(np.array([1.0]), 1e-3)
    assert first is not None
    assert np.allclose(first, 1000.0)
    again = diff.update(np.array([5.0]), 0.0)  # duplicate stamp: ignored
    assert again is not None
    assert np.allclose(again, first)
    diff.reset()
    assert diff.update(np.array([2.0]), 1e-3) is None


def test_matched_low_pass_lags_like_the_differentiator() -> None:
    """On a ramp the matched low-pass lags by ``tau + dt / 2``, the differentiator's lag
    (the mean of two samples: half a step; the low-pass: ``tau``, exact for a ramp); the
    first sample is its own estimate, a duplicate stamp changes nothing."""
    cutoff, dt = 50.0, 1e-3
    tau = 1.0 / (2 * np.pi * cutoff)
    smooth = MatchedLowPass(cutoff)
    t = np.arange(0.0, 0.5, dt)
    assert smooth.update(np.array([t[0], -2.0]), 0.0).tolist() == [t[0], -2.0]
    out = np.zeros(2)
    for tk in t[1:]:
        out = smooth.update(np.array([tk, -2.0]), dt)
    assert out[0] == pytest.approx(t[-1] - (tau + dt / 2), abs=1e-12)
    assert out[1] == pytest.approx(-2.0, abs=1e-12)
    assert smooth.update(np.array([5.0, 5.0]), 0.0).tolist() == out.tolist()
    smooth.reset()
    assert smooth.update(np.array([2.0, 3.0]), dt).tolist() == [2.0, 3.0]


def test_contact_hysteresis() -> None:
    """Active above the threshold, released below the release force; a contact without a
    wrench keeps its state for later but is not reported, and makes a support contact's
    state unknown."""
    placements = np.zeros((2, 2, 4, 4))
    placements[:] = np.eye(4)  # wrench frame = sole frame: the normal force is f_z
    placements[0, 1, :3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # contact 1: f_y is normal
    thresholds, releases = np.array([30.0, 10.0]), np.array([15.0, 5.0])
    support = np.array([True, False])
    state = np.zeros(2, dtype=bool)
    normal, reported = np.zeros(2), np.zeros(2, dtype=bool)
    wrenches = np.zeros((2, 6))
    # At the threshold (30) not yet active, at the release force (15) still active.
    forces = [0, 20, 30, 31, 25, 15, 14.9, 29, 31, None, 14, 31]
    expected_state = [False, False, False, True, True, True, False, False, True, True, False,
                      True]
    for force, want in zip(forces, expected_state, strict=True):
        has = np.array([force is not None, True])
        wrenches[0, 2] = 0.0 if force is None else force
        wrenches[1, 1] = 6.0  # contact 1: f_y, rotated onto its sole normal
        unknown = kernels.contact_states(placements, wrenches, has, thresholds, releases,
                                         support, state, normal, reported)
        assert state[0] == want
        assert reported[0] == (want and force is not None)
        assert unknown == (force is None)
        assert np.isnan(normal[0]) == (force is None)
        assert normal[1] == 6.0
        assert not state[1]  # never above its 10 N threshold
