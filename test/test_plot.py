"""The figure's data: long series as their envelope (every bucket's extremes and gaps
kept), streamed batch by batch with the same result as the whole."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stability_monitor.figure import Envelope, Spans, envelope


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 5000), st.integers(1, 300), st.integers(0, 2**32 - 1),
       st.floats(0.0, 0.9))
def test_envelope_keeps_each_buckets_extremes_and_gaps(n: int, buckets: int, seed: int,
                                                       gaps: float) -> None:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = rng.normal(size=n)
    y[rng.random(n) < gaps] = np.nan
    y[n // 3:n // 3 + n // 10] = np.nan  # a long gap
    out_t, out_y = envelope(t, y, buckets)
    if -(-n // buckets) <= 2:  # short: drawn as it is
        assert out_t is t
        assert out_y is y
        return
    assert len(out_t) == len(out_y) <= 2 * buckets
    assert np.all(np.diff(out_t[np.isfinite(out_t)]) >= 0)  # in time order
    # Every point drawn is a sample; every finite extreme of a bucket is drawn.
    size = -(-n // buckets)
    lookup = dict(zip(t.tolist(), y.tolist(), strict=True))
    for time, value in zip(out_t.tolist(), out_y.tolist(), strict=True):
        if np.isfinite(value):
            assert lookup[time] == value
    for k in range(0, n, size):
        part = y[k:k + size]
        drawn = out_y[2 * (k // size):2 * (k // size) + 2]
        if np.isnan(part).all():
            assert np.isnan(drawn).all()  # a gap stays a gap
        else:
            assert sorted(drawn.tolist()) == [np.nanmin(part), np.nanmax(part)]


def _cuts(rng: np.random.Generator, n: int) -> list[int]:
    """Random batch boundaries of n rows (batches of 1 row to all of them)."""
    inner = sorted(set(rng.integers(0, n, rng.integers(0, 12)).tolist()))
    return [0, *inner, n]


@settings(max_examples=60, deadline=None)
@given(st.integers(5, 3000), st.integers(1, 200), st.integers(0, 2**32 - 1))
def test_streamed_envelope_equals_the_envelope_of_the_whole(n: int, buckets: int,
                                                           seed: int) -> None:
    """Fed in batches of any size, the envelope is the one of the whole series (ties in a
    bucket split by a batch boundary keep the earlier row, as argmin does)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = np.round(rng.normal(size=n), 1)  # many ties
    y[rng.random(n) < 0.3] = np.nan
    size = -(-n // buckets)
    streamed = Envelope(size)
    cuts = _cuts(rng, n)
    for a, b in itertools.pairwise(cuts):
        streamed.add(t[a:b], y[a:b])
    whole_t, whole_y = envelope(t, y, buckets)
    out_t, out_y = streamed.points()
    np.testing.assert_array_equal(out_t, whole_t)
    np.testing.assert_array_equal(out_y, whole_y)
    assert streamed.finite() == bool(np.isfinite(y).any())


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 500), st.integers(0, 2**32 - 1))
def test_streamed_spans_are_the_runs_of_the_whole(n: int, seed: int) -> None:
    """A run ends at the first row after it, or at the last row."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    on = rng.random(n) < rng.uniform(0.1, 0.9)
    expected = []
    k = 0
    while k < n:
        if on[k]:
            stop = k
            while stop < n and on[stop]:
                stop += 1
            expected.append((float(t[k]), float(t[min(stop, n - 1)])))
            k = stop
        else:
            k += 1
    spans = Spans()
    cuts = _cuts(rng, n)
    for a, b in itertools.pairwise(cuts):
        spans.add(t[a:b], on[a:b])
    assert spans.spans() == expected
