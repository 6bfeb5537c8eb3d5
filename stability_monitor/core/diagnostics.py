"""What a row of criteria says about itself: the diagnostics of the node and ``analyze``.

One table (:func:`_diagnostics`) of every message a row can carry, read row by row for
``/diagnostics`` (:func:`describe`) and column-wise for ``analyze``'s summary
(:func:`summarize`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from .criteria import GROUND_POINTS, Criteria
from .flags import (
    ACCELERATION_UNKNOWN,
    CONTACT_UNKNOWN,
    ERROR,
    FAILED,
    FLIGHT,
    NO_SUPPORT,
    OTHERS_UNKNOWN,
    OUTSIDE,
    TIME_JUMP,
    WARN,
    WRENCH_INVALID,
    WRENCH_MISSING,
)

__all__ = ['describe', 'summarize']


def _diagnostics(flags: Any, states: Sequence[Any], contacts: tuple[str, ...]
                 ) -> Iterator[tuple[int, str, Any]]:
    """Every diagnostic a row can carry: ``(level, message, whether it does)``.

    The one table behind :func:`describe` (one row as Python ints, for ``/diagnostics``)
    and :func:`summarize` (whole columns as arrays, for ``analyze``): ``flags`` is a row's
    flags or the flags column, ``states[k]`` contact ``k``'s wrench state(s).
    """
    ok = flags & FAILED == 0
    yield ERROR, 'sample could not be processed', flags & FAILED != 0
    yield WARN, 'time jumped backwards: filters reset', flags & TIME_JUMP != 0
    yield (WARN, 'accelerations not known yet (filters starting)',
           flags & ACCELERATION_UNKNOWN != 0)
    for name, state in zip(contacts, states, strict=True):
        yield WARN, f'{name}: wrench missing or stale', (state == WRENCH_MISSING) & ok
        yield WARN, f'{name}: wrench holds NaN/Inf or absurd values', state == WRENCH_INVALID
    yield (WARN, 'support contact state unknown (its wrench is missing, stale or invalid): '
           'support polygon and margins undefined', flags & CONTACT_UNKNOWN != 0)
    yield WARN, 'no support contact active', (flags & NO_SUPPORT != 0) & ok
    yield (WARN, 'flight: the ground reaction is below 5 % of the weight: ground points '
           'undefined', flags & FLIGHT != 0)
    yield (WARN, 'a hand/tool wrench is missing: model ZMP and FRI undefined',
           (flags & OTHERS_UNKNOWN != 0) & ok)
    for name, bit in OUTSIDE.items():
        yield WARN, f'{name} outside the support polygon', flags & bit != 0


def describe(criteria: Criteria, i: int, contacts: tuple[str, ...]) -> list[tuple[int, str]]:
    """The diagnostics of row ``i``: ``(level, message)`` pairs."""
    out: list[tuple[int, str]] = []
    states = criteria.wrench_state[i].tolist()
    for level, message, carried in _diagnostics(int(criteria.flags[i]), states, contacts):
        if carried:
            point = message.split(' ', 1)[0]
            detail = ''
            if point in OUTSIDE:
                margin = float(criteria.margins[i, GROUND_POINTS.index(point)])
                detail = f' by {-margin * 1000:.0f} mm'
            out.append((level, message + detail))
    return out


def summarize(criteria: Criteria, contacts: tuple[str, ...]) -> dict[str, int]:
    """How many rows of ``criteria`` carry each warning.

    Failed rows are counted by their reasons where they fail, not here.
    """
    counts: dict[str, int] = {}
    states = [criteria.wrench_state[:, k] for k in range(len(contacts))]
    for level, message, carried in _diagnostics(criteria.flags, states, contacts):
        n = int(np.count_nonzero(carried))
        if n and level < ERROR:
            counts[message] = n
    return counts
