"""The lines of ``stability.csv``, formatted by a compiled kernel, byte for byte as ``%``.

Each number is written as Python's ``'%.9g' % x`` writes it (an undefined value as an empty
field): nine significant digits, correctly rounded, in fixed notation for decimal exponents
-4 to 8 and in exponent notation otherwise, trailing zeros dropped. Python formats a float
in about 0.3 µs, which made the CSV the largest single cost of ``analyze`` (61 numbers a
row); the kernel writes a whole block of rows into one byte buffer.

How the digits are found: for ``a = |x|`` with decimal exponent ``e``, ``s = a * 10**(8 - e)``
lies in ``[1e8, 1e9)`` and its nearest integer holds the nine digits. ``s`` is computed in
double precision with one multiplication or division by a power of ten (exact up to
``10**22``, correctly rounded beyond), so its error is below ``2.3e-7`` (two roundings of
``2**-53`` relative, ``s < 1e9``). Rounding ``s`` is therefore exact unless its fraction
lies within that error of one half; the kernel leaves such a value (its fraction within
``_GUARD`` of a half: about one in 500,000), subnormal and huge ones (``|e| > 290``) to
Python's own formatting, which :class:`RowFormatter` applies to that row alone. (The bound
is tighter: the power of ten is exact up to ``10**22``, else within ``2**-53`` relative,
and the product's own rounding is within ``2**-24`` absolute for ``s < 2**30``: ``1.7e-7``;
the guard is six times that.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..core.jit import njit

#: ``10**k`` for k = 0..308, each the double nearest to it (Python's own parsing).
_POW10 = np.array([float(f'1e{k}') for k in range(309)])

#: Half-way within this of the scaled value's fraction: Python formats the value.
_GUARD = 1e-6

#: The largest decimal exponent the kernel formats (beyond: Python).
_MAX_EXPONENT = 290

#: Contacts a :class:`RowFormatter` can label (their set is an int64 bit mask).
MAX_CONTACTS = 63

#: The longest field the kernel writes: a three-digit exponent, ``-1.23456789e-100``.
FIELD_BYTES = 16



@njit(cache=True)
def _put_int(out: np.ndarray, pos: int, value: int, width: int) -> int:
    """``value >= 0`` in decimal, zero-padded to ``width`` digits; the next position."""
    count = 1
    rest = value // 10
    while rest:
        count += 1
        rest //= 10
    count = max(count, width)
    for k in range(count - 1, -1, -1):
        out[pos + k] = 48 + value % 10
        value //= 10
    return pos + count


@njit(cache=True)
def _put_number(out: np.ndarray, pos: int, x: float) -> int:
    """``'%.9g' % x`` at ``pos`` (nothing for NaN); the next position, or -1 to leave it."""
    if math.isnan(x):
        return pos
    if math.copysign(1.0, x) < 0.0:
        out[pos] = 45
        pos += 1
        a = -x
    else:
        a = x
    if a == 0.0:
        out[pos] = 48
        return pos + 1
    if a == np.inf:
        out[pos], out[pos + 1], out[pos + 2] = 105, 110, 102  # inf
        return pos + 3
    e = int(np.floor(np.log10(a)))
    if e > _MAX_EXPONENT or e < -_MAX_EXPONENT:
        return -1
    digits = 0
    for _ in range(3):  # log10's floor may be one off near a power of ten
        p = 8 - e
        s = a * _POW10[p] if p >= 0 else a / _POW10[-p]
        if s < 1e8:
            e -= 1
            continue
        if s >= 1e9:
            e += 1
            continue
        whole = np.floor(s)
        fraction = s - whole
        if abs(fraction - 0.5) < _GUARD:
            return -1
        digits = int(whole) + (1 if fraction > 0.5 else 0)
        if digits == 1_000_000_000:  # rounded up to the next power of ten
            digits = 100_000_000
            e += 1
        break
    if digits == 0:
        return -1
    kept = 9  # significant digits after the trailing zeros are dropped
    while digits % 10 == 0:
        digits //= 10
        kept -= 1
    if -4 <= e < 9:
        if e < 0:
            out[pos], out[pos + 1] = 48, 46  # 0.
            pos += 2
            for _ in range(-e - 1):
                out[pos] = 48
                pos += 1
            return _put_int(out, pos, digits, kept)
        if kept <= e + 1:  # an integer: the dropped zeros come back
            pos = _put_int(out, pos, digits, kept)
            for _ in range(e + 1 - kept):
                out[pos] = 48
                pos += 1
            return pos
        fraction_digits = kept - e - 1
        scale = 10 ** fraction_digits
        pos = _put_int(out, pos, digits // scale, 1)
        out[pos] = 46
        return _put_int(out, pos + 1, digits % scale, fraction_digits)
    scale = 10 ** (kept - 1)
    out[pos] = 48 + digits // scale
    pos += 1
    if kept > 1:
        out[pos] = 46
        pos = _put_int(out, pos + 1, digits % scale, kept - 1)
    out[pos] = 101
    out[pos + 1] = 45 if e < 0 else 43
    return _put_int(out, pos + 2, abs(e), 2)


@njit(cache=True, nogil=True)  # CsvWriter formats in a thread
def format_rows(stamps: np.ndarray, labels: np.ndarray, label_bytes: np.ndarray,
                label_starts: np.ndarray, values: np.ndarray, out: np.ndarray
                ) -> tuple[int, int]:
    """Write rows as CSV lines into ``out``: stamp, label, numbers.

    Args:
        stamps: Header stamps [ns], int64, one per row (written ``sec.nanosec``).
        labels: Each row's index into the labels (the ``contacts`` column).
        label_bytes: The labels' UTF-8 bytes, one after another.
        label_starts: Where each label starts in ``label_bytes`` (and where the last ends).
        values: The numeric columns ``(rows, columns)``.
        out: The buffer, large enough for every row (:data:`FIELD_BYTES` a number).

    Returns:
        The bytes written and the rows done: fewer than all when a row holds a number the
        kernel leaves to Python (that row is not written).
    """
    pos = 0
    for row in range(values.shape[0]):
        start = pos
        stamp = stamps[row]
        seconds = stamp // 1_000_000_000
        if seconds < 0:
            out[pos] = 45
            pos += 1
            seconds = -seconds
        pos = _put_int(out, pos, seconds, 1)
        out[pos] = 46
        pos = _put_int(out, pos + 1, stamp % 1_000_000_000, 9)
        out[pos] = 44
        pos += 1
        label = labels[row]
        for k in range(label_starts[label], label_starts[label + 1]):
            out[pos] = label_bytes[k]
            pos += 1
        for column in range(values.shape[1]):
            out[pos] = 44
            pos = _put_number(out, pos + 1, values[row, column])
            if pos < 0:
                return start, row
        out[pos] = 10
        pos += 1
    return pos, values.shape[0]


def python_line(stamp: int, label: str, row: Sequence[float]) -> str:
    """One line as Python's ``%.9g`` writes it (the kernel's reference, and its fallback)."""
    fields = [f'{stamp // 1_000_000_000}.{stamp % 1_000_000_000:09d}', label]
    fields.extend('' if math.isnan(v) else f'{v:.9g}' for v in row)
    return ','.join(fields) + '\n'


class RowFormatter:
    """Format blocks of rows into CSV bytes; one label per distinct set of active contacts.

    One formatter per file: its buffer and labels are not shared between threads.

    Args:
        contacts: The contacts' names (the ``contacts`` column joins the active ones by
            ``+``), at most :data:`MAX_CONTACTS` (a set of them is a bit mask).
        columns: The numeric columns.
    """

    def __init__(self, contacts: Sequence[str], columns: int) -> None:
        if len(contacts) > MAX_CONTACTS:
            raise ValueError(f'{len(contacts)} contacts: the CSV writer labels at most '
                             f'{MAX_CONTACTS} (a set of active contacts is a 63-bit mask)')
        self.contacts = tuple(contacts)
        self.columns = columns
        self._labels: dict[int, int] = {}
        self._texts: list[str] = []
        self._bytes = np.empty(0, dtype=np.uint8)
        self._starts = np.zeros(1, dtype=np.int64)
        self._out = np.empty(0, dtype=np.uint8)
        self._weights = np.left_shift(1, np.arange(len(self.contacts), dtype=np.int64))

    def _label_indices(self, active: np.ndarray) -> np.ndarray:
        codes = active.astype(bool).astype(np.int64) @ self._weights
        distinct, inverse = np.unique(codes, return_inverse=True)
        for code in distinct.tolist():
            if code not in self._labels:
                self._add_label(code)
        lookup = np.array([self._labels[c] for c in distinct.tolist()], dtype=np.int64)
        return lookup[inverse.reshape(-1)]

    def _add_label(self, code: int) -> None:
        text = '+'.join(n for k, n in enumerate(self.contacts) if code >> k & 1)
        self._labels[code] = len(self._texts)
        self._texts.append(text)
        encoded = np.frombuffer(text.encode(), dtype=np.uint8)
        self._bytes = np.concatenate([self._bytes, encoded])
        self._starts = np.append(self._starts, len(self._bytes))

    def format(self, stamps: np.ndarray, active: np.ndarray, values: np.ndarray) -> bytes:
        """The lines of a block: stamps [ns] (n,), active contacts (n, contacts), values."""
        n = len(values)
        stamps = np.asarray(stamps)
        if (values.shape != (n, self.columns) or active.shape != (n, len(self.contacts))
                or stamps.shape != (n,)):
            raise ValueError(f'rows of shape {values.shape}, active contacts of shape '
                             f'{active.shape} and stamps of shape {stamps.shape} for '
                             f'{self.columns} columns and {len(self.contacts)} contacts')
        if not np.issubdtype(stamps.dtype, np.integer):
            raise ValueError(f'stamps of type {stamps.dtype}: integer nanoseconds expected')
        stamps = np.ascontiguousarray(stamps, dtype=np.int64)
        labels = self._label_indices(active)
        values = np.ascontiguousarray(values, dtype=np.float64)
        size = n * (self.columns * (FIELD_BYTES + 1) + 32
                    + int(np.diff(self._starts).max(initial=0)))
        if len(self._out) < size:
            self._out = np.empty(size, dtype=np.uint8)
        parts = []
        start = 0
        while start < n:
            written, done = format_rows(stamps[start:], labels[start:], self._bytes,
                                        self._starts, values[start:], self._out)
            parts.append(self._out[:written].tobytes())
            start += done
            if start < n:  # a number the kernel leaves to Python
                parts.append(python_line(int(stamps[start]), self._texts[labels[start]],
                                         values[start].tolist()).encode())
                start += 1
        return b''.join(parts)
