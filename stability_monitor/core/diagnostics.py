"""What a row of criteria says about itself: the diagnostics of the node and ``analyze``.

One table (:func:`_diagnostics`) of every message a row can carry about its inputs (the
node's and the sensors' health), read row by row for ``/diagnostics`` (:func:`describe`)
and column-wise for ``analyze``'s summary (:func:`summarize`); and :func:`balance`, the
robot's balance in one status: stable, at risk or falling, with the point that says so.
"""

from __future__ import annotations

import math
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
    OK,
    OTHERS_UNKNOWN,
    OUTSIDE,
    TIME_JUMP,
    WARN,
    WRENCH_INVALID,
    WRENCH_MISSING,
    ZMP_OUTSIDE,
)

__all__ = ['balance', 'describe', 'summarize']


def _diagnostics(flags: Any, states: Sequence[Any], contacts: tuple[str, ...], *,
                 balance_too: bool) -> Iterator[tuple[int, str, Any]]:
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
    yield (WARN, 'a hand/tool wrench is missing: model ZMP and FRI undefined',
           (flags & OTHERS_UNKNOWN != 0) & ok)
    # The model ZMP outside the polygon means model, sensors or estimates disagree.
    yield WARN, 'zmp outside the support polygon', flags & ZMP_OUTSIDE != 0
    if balance_too:  # analyze's summary counts the balance states as well
        yield WARN, 'no support contact active', (flags & NO_SUPPORT != 0) & ok
        yield (WARN, 'flight: the ground reaction is below 5 % of the weight: ground points '
               'undefined', flags & FLIGHT != 0)
        for name, bit in OUTSIDE.items():
            if name != 'zmp':
                yield WARN, f'{name} outside the support polygon', flags & bit != 0


#: What :func:`describe` said of a row's flags and wrench states (with the contacts and
#: ``balance_too``), when its text holds no margin: a row like an earlier one is not
#: described again.
_DESCRIBED: dict[tuple[Any, ...], tuple[tuple[int, str], ...]] = {}


def describe(criteria: Criteria, i: int, contacts: tuple[str, ...], *,
             balance_too: bool = True) -> list[tuple[int, str]]:
    """The diagnostics of row ``i``: ``(level, message)`` pairs.

    Args:
        criteria: The rows.
        i: The row.
        contacts: Contact names.
        balance_too: Also the balance messages (points outside, flight, no support);
            the node reports those in its balance status (:func:`balance`) instead.
    """
    flags = int(criteria.flags[i])
    states = criteria.wrench_state[i].tolist()
    key = (flags, *states, contacts, balance_too)
    known = _DESCRIBED.get(key)
    if known is not None:  # the same flags and states before, and no margin in the text
        return list(known)
    out: list[tuple[int, str]] = []
    margins = False
    for level, message, carried in _diagnostics(flags, states, contacts,
                                                balance_too=balance_too):
        if carried:
            point = message.split(' ', 1)[0]
            detail = ''
            if point in OUTSIDE:
                margin = float(criteria.margins[i, GROUND_POINTS.index(point)])
                detail = f' by {-margin * 1000:.0f} mm'
                margins = True
            out.append((level, message + detail))
    if not margins:
        if len(_DESCRIBED) >= 4096:
            _DESCRIBED.clear()
        _DESCRIBED[key] = tuple(out)
    return out


def summarize(criteria: Criteria, contacts: tuple[str, ...]) -> dict[str, int]:
    """How many rows of ``criteria`` carry each warning.

    Failed rows are counted by their reasons where they fail, not here.
    """
    counts: dict[str, int] = {}
    states = [criteria.wrench_state[:, k] for k in range(len(contacts))]
    for level, message, carried in _diagnostics(criteria.flags, states, contacts,
                                                balance_too=True):
        n = int(np.count_nonzero(carried))
        if n and level < ERROR:
            counts[message] = n
    return counts


#: The points whose leaving the polygon puts the robot at risk, and the one that, outside,
#: means it is falling (the static criterion).
AT_RISK = ('capture_point', 'zram', 'fri')
FALLING = 'gcom'
_AT_RISK_COLUMNS = tuple((name, GROUND_POINTS.index(name)) for name in AT_RISK)
_FALLING_COLUMN = GROUND_POINTS.index(FALLING)
_CAPTURE_POINT_COLUMN = GROUND_POINTS.index('capture_point')


def balance(criteria: Criteria, i: int) -> tuple[int, str] | None:
    """The robot's balance at row ``i``: ``(level, message)``, None when unknown.

    * falling (ERROR): flight, no support contact, or the ground CoM outside the support
      polygon;
    * at risk (WARN): the capture point (a step is needed), the ZRAM point or the FRI
      point (the stance foot rotates) outside;
    * stable (OK): each point inside; the message gives the capture point's margin.
    """
    flags = int(criteria.flags[i])
    if flags & (FAILED | CONTACT_UNKNOWN):
        return None
    if flags & FLIGHT:
        return ERROR, 'falling: flight (no ground reaction)'
    if flags & NO_SUPPORT:
        return ERROR, 'falling: no support contact'
    margins = criteria.margins[i].tolist()
    gcom = margins[_FALLING_COLUMN]
    if gcom < 0.0:
        return ERROR, f'falling: gcom outside the support polygon by {-gcom * 1000:.0f} mm'
    outside = [(name, margins[k]) for name, k in _AT_RISK_COLUMNS if margins[k] < 0.0]
    if outside:
        return WARN, 'at risk: ' + '; '.join(
            f'{name} outside the support polygon by {-m * 1000:.0f} mm' for name, m in outside)
    cp = margins[_CAPTURE_POINT_COLUMN]
    if math.isnan(cp):
        return OK, 'stable'
    return OK, f'stable: capture point {cp * 1000:.0f} mm inside'
