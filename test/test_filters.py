"""The causal differentiator's lag, measured, and contact hysteresis."""

from __future__ import annotations

import numpy as np
import pytest

from stability_monitor.core.filters import ContactDetector, Differentiator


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


def test_contact_hysteresis() -> None:
    contact = ContactDetector(threshold=30.0, release_ratio=0.5)
    forces = [0, 20, 31, 25, 16, 14, 29, 31]
    states = [contact.update(f) for f in forces]
    assert states == [False, False, True, True, True, False, False, True]
