"""``core/streams.py``: an input's period and jitter, however its stamps come."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from stability_monitor.core.samples import WrenchSample
from stability_monitor.core.streams import Stream


def _estimated_afresh(stream: Stream) -> tuple[int | None, int]:
    """Period and jitter recomputed from the stream's current differences."""
    fresh = Stream(stream.timeout)
    fresh._diffs.extend(stream._diffs)
    if fresh._diffs:
        fresh._estimate()
    return fresh.period, fresh.jitter


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.just(1_000_000), st.just(2_000_000), st.integers(-3_000_000,
                                                                             30_000_000)),
                min_size=1, max_size=80))
def test_period_and_jitter_are_those_of_the_recent_differences(steps: list[int]) -> None:
    """Mostly steady steps (the estimate is then kept, not recomputed), with gaps,
    duplicates, late messages and jumps back: always what the differences give."""
    stream = Stream(50_000_000)
    stamp = 10**12
    for step in steps:
        stamp += step
        stream.add(stamp, WrenchSample(stamp, 'f', None, None))  # type: ignore[arg-type]
        if stream._diffs:
            assert (stream.period, stream.jitter) == _estimated_afresh(stream)
