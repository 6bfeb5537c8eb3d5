"""The compiled CSV formatter writes every number as Python's ``'%.9g'`` does."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stability_monitor.io.csv_format import (
    MAX_CONTACTS,
    RowFormatter,
    format_rows,
    python_line,
)
from stability_monitor.io.table import CsvWriter


def python_field(x: float) -> str:
    return '' if math.isnan(x) else '%.9g' % x  # noqa: UP031 - the format under test


def formatted(values: list[float]) -> list[str]:
    """The formatter's field for each of ``values``, one row each (a row the kernel leaves
    to Python is all Python's)."""
    formatter = RowFormatter(('left',), 1)
    n = len(values)
    text = formatter.format(np.zeros(n, dtype=np.int64), np.ones((n, 1), dtype=bool),
                            np.array(values, dtype=float).reshape(n, 1)).decode()
    assert text.endswith('\n')
    return [line.split(',')[2] for line in text[:-1].split('\n')]


def left_to_python(x: float) -> bool:
    """Whether the kernel leaves ``x`` to Python."""
    out = np.empty(64, dtype=np.uint8)
    _, done = format_rows(np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64),
                          np.empty(0, dtype=np.uint8), np.zeros(2, dtype=np.int64),
                          np.array([[x]]), out)
    return done == 0


#: Powers of ten and the notation switches (decimal exponents -5/-4 and 8/9), rounding up
#: into the next power, signs, zeros, infinities, the kernel's largest exponents.
EDGES = [0.0, -0.0, 1.0, -1.0, 0.5, 1e9, 1e-4, 1e-5, 0.000099999999996, 999999999.4999,
         99999999.94, 123456789.0, 1234567890.0, 0.1, 1 / 3, -2 / 3, 1e16, 1e290, 1e-290,
         9.99999999e290, -9.999999996e-290, math.inf, -math.inf, math.nan, 2.5e-7,
         0.000123456789012, 12345.6789, 100.0, 1e8, 123.0, 9.999999996,
         9.9999999995e-5]

#: What the kernel leaves to Python: exact ties of the ninth digit (Python rounds them to
#: even), values within round-off of one, and exponents beyond the kernel's.
HARD = [1234567895.0, 1234567885.0, 12345678.25, 6.103515625e-05, 999999999.5, 12345678.35,
        1.000000005, 99999999.95, 1e-300, 5e-324, 2.2250738585072014e-308,
        1.7976931348623157e308, 1e291]


def test_edge_values_are_formatted_as_python_does() -> None:
    assert formatted(EDGES + HARD) == [python_field(x) for x in EDGES + HARD]
    assert [x for x in EDGES if left_to_python(x)] == []
    assert all(left_to_python(x) for x in HARD)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
                min_size=1, max_size=40))
def test_any_float_is_formatted_as_python_does(values: list[float]) -> None:
    assert formatted(values) == [python_field(x) for x in values]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 2**64 - 1), min_size=1, max_size=40))
def test_any_bit_pattern_is_formatted_as_python_does(words: list[int]) -> None:
    values = [struct.unpack('<d', struct.pack('<Q', w))[0] for w in words]
    assert formatted(values) == [python_field(x) for x in values]


def test_rows_python_formats_are_spliced_in_order() -> None:
    """Rows holding a number the kernel leaves to Python (subnormal, huge, near a tie)
    come back in their place; the stamps (negative ones too) and the labels are right."""
    rng = np.random.default_rng(3)
    n = 200
    values = rng.standard_normal((n, 5)) * 10.0 ** rng.integers(-6, 10, (n, 5))
    values[rng.random((n, 5)) < 0.1] = np.nan
    values[[3, 4, 50, 199], 2] = [5e-324, 1e300, 1234567892.5, -1e-310]
    stamps = rng.integers(-5 * 10**9, 10**12, n)
    contacts = ('left_foot', 'right_nanny', 'hand')  # 'nan' in a name is not a NaN
    active = rng.random((n, 3)) < 0.5
    text = RowFormatter(contacts, 5).format(stamps, active, values).decode()
    expected = []
    for stamp, flags, row in zip(stamps.tolist(), active, values.tolist(), strict=True):
        label = '+'.join(c for c, a in zip(contacts, flags, strict=True) if a)
        fields = ','.join(python_field(x) for x in row)
        expected.append(f'{stamp // 10**9}.{stamp % 10**9:09d},{label},{fields}\n')
    assert text == ''.join(expected)


def test_labels_of_many_contacts_and_any_truth_values() -> None:
    """Every set of up to MAX_CONTACTS contacts has its own label (a bit mask: no
    overflow at the top bit); a nonzero flag is active whatever its value."""
    contacts = tuple(f'c{k}' for k in range(MAX_CONTACTS))
    n = MAX_CONTACTS + 2
    active = np.zeros((n, MAX_CONTACTS), dtype=np.int8)
    for row in range(MAX_CONTACTS):
        active[row, row] = 2
    active[-2, -2:] = -1
    active[-1, :] = 1
    lines = RowFormatter(contacts, 0).format(np.arange(n), active, np.empty((n, 0))).decode()
    labels = [line.split(',')[1] for line in lines.splitlines()]
    assert labels == [*contacts, 'c61+c62', '+'.join(contacts)]
    with pytest.raises(ValueError, match='at most 63'):
        RowFormatter((*contacts, 'one_more'), 1)


def test_malformed_blocks_are_refused() -> None:
    formatter = RowFormatter(('l', 'r'), 2)
    good = (np.arange(3), np.ones((3, 2), dtype=bool), np.zeros((3, 2)))
    assert formatter.format(*good).decode().splitlines()[0] == '0.000000000,l+r,0,0'
    with pytest.raises(ValueError, match='stamps of shape'):  # would read past the end
        formatter.format(np.arange(2), *good[1:])
    with pytest.raises(ValueError, match='integer nanoseconds'):
        formatter.format(np.arange(3) * 0.5, *good[1:])
    with pytest.raises(ValueError, match='active contacts of shape'):
        formatter.format(good[0], np.ones((3, 1), dtype=bool), good[2])


@pytest.mark.parametrize('columns', [0, 1, 3])
def test_python_line_is_the_kernels_line(columns: int) -> None:
    values = np.linspace(-2.5, 7.0, 4 * columns).reshape(4, columns)
    stamps = np.array([-1, 0, 10**9 + 5, 2**62])
    text = RowFormatter(('a',), columns).format(stamps, np.ones((4, 1), dtype=bool), values)
    assert text.decode() == ''.join(python_line(int(t), 'a', row.tolist())
                                    for t, row in zip(stamps, values, strict=True))


def test_the_writer_writes_the_header_blocks_and_integer_level(tmp_path) -> None:
    columns = ('t', 'contacts', 'cop_x', 'level')
    path = tmp_path / 'stability.csv'
    writer = CsvWriter(path, columns, ('l', 'r'))
    n = 5000  # more than one block
    rows = np.column_stack([np.linspace(-1, 1, n), np.full(n, 2.0)])
    active = np.zeros((n, 2), dtype=bool)
    active[::2, 0] = True
    writer.write(np.arange(n) * 1_000_000, active, rows)
    writer.close()
    lines = path.read_text().splitlines()
    assert lines[0] == 't,contacts,cop_x,level'
    assert len(lines) == n + 1
    assert lines[1] == f'0.000000000,l,{python_field(-1.0)},2'
    assert lines[2] == f'0.001000000,,{python_field(rows[1, 0])},2'
    assert lines[-1] == f'4.999000000,,{python_field(1.0)},2'


def test_the_writer_raises_an_error_of_its_thread(tmp_path) -> None:
    """The rows are formatted and written by a thread: a write that fails there (a full
    disk) is raised by the next write or by close, not lost; the arrays handed over may
    be reused at once."""
    writer = CsvWriter(tmp_path / 'stability.csv', ('t', 'contacts', 'x'), ('l',))
    stamps, active, rows = np.arange(3), np.ones((3, 1), dtype=bool), np.ones((3, 1))
    writer.write(stamps, active, rows)
    rows[:] = 7.0  # after the hand-over: not in the file
    writer.close()
    assert (tmp_path / 'stability.csv').read_text().splitlines()[1:] == [
        f'0.00000000{k},l,1' for k in range(3)]

    class FullDisk:
        def write(self, data: bytes) -> int:
            raise OSError(28, 'No space left on device')

        def close(self) -> None:
            pass

    writer = CsvWriter(tmp_path / 'other.csv', ('t', 'contacts', 'x'), ('l',))
    writer._stream.close()
    writer._stream = FullDisk()
    writer.write(stamps, active, rows)
    with pytest.raises(OSError, match='No space left'):  # the first batch's error
        writer.write(stamps, active, rows)
    writer.close()
