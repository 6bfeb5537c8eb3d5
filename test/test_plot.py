"""The figure's envelope of long series: every bucket's extremes and gaps kept."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stability_monitor.plot import envelope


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
