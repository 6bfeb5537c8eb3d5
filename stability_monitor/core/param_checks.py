"""The checks of parameter values; each raises a ConfigError naming the key."""

from __future__ import annotations

import difflib
import math
from typing import Any

import numpy as np

from .errors import ConfigError


def typed(key: str, value: Any, kind: type) -> Any:
    """``value`` as ``kind`` (ints accepted as floats; NaN and Inf refused)."""
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f'parameter {key!r} must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'parameter {key!r} must be finite, got {value!r}')
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'parameter {key!r} must be an integer, got {value!r}')
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'parameter {key!r} must be true or false, got {value!r}')
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f'parameter {key!r} must be a string, got {value!r}')
        return value
    if not isinstance(value, list | tuple):
        raise ConfigError(f'parameter {key!r} must be a list, got {value!r}')
    return list(value)


def positive(key: str, value: float, *, upper: float | None = None) -> float:
    """``value`` > 0 (and <= ``upper``)."""
    if value <= 0.0 or (upper is not None and value > upper):
        bound = f' and at most {upper}' if upper is not None else ''
        raise ConfigError(f'parameter {key!r} must be positive{bound}, got {value}')
    return value


def at_most_one(key: str, value: float) -> float:
    """``value`` in (0, 1]."""
    return positive(key, value, upper=1.0)


def at_least_one(key: str, value: int) -> int:
    """``value`` >= 1."""
    if value < 1:
        raise ConfigError(f'parameter {key!r} must be at least 1, got {value}')
    return value


def not_negative(key: str, value: float) -> float:
    """``value`` >= 0."""
    if value < 0.0:
        raise ConfigError(f'parameter {key!r} must be zero or positive, got {value}')
    return value


def suggest(key: str, valid: list[str]) -> str:
    """`` (did you mean ...?)`` for the nearest valid key, or empty."""
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    return f' (did you mean {close[0]!r}?)' if close else ''


def choice(choices: tuple[str, ...]) -> Any:
    """A check that the value is one of ``choices``."""
    def check(key: str, value: str) -> str:
        if value not in choices:
            raise ConfigError(f'parameter {key!r} must be one of {", ".join(choices)}; '
                              f'got {value!r}{suggest(value, list(choices))}')
        return value
    return check


def sole_polygon(key: str, values: list[Any]) -> tuple[tuple[float, float], ...]:
    """A strictly convex polygon ``x1, y1, x2, y2, ...``, made counter-clockwise."""
    numbers = [typed(key, v, float) for v in values]
    if len(numbers) % 2 or len(numbers) < 6:
        raise ConfigError(
            f'parameter {key!r} must list at least 3 vertices as x1, y1, x2, y2, ... '
            f'(got {len(numbers)} numbers)')
    vertices = np.asarray(numbers).reshape(-1, 2)
    edges = np.roll(vertices, -1, axis=0) - vertices
    following = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
    scale = float(np.max(np.abs(edges))) ** 2
    if np.all(turns > 1e-9 * scale):
        ordered = vertices
    elif np.all(turns < -1e-9 * scale):
        ordered = vertices[::-1]
    else:
        raise ConfigError(
            f'parameter {key!r} must be a strictly convex polygon with vertices in order '
            '(counter-clockwise seen from above the sole)')
    return tuple((float(x), float(y)) for x, y in ordered)


def flat_vertices(value: tuple[tuple[float, float], ...]) -> list[float]:
    """Vertices back to the flat ``x1, y1, ...`` form of the file."""
    return [v for xy in value for v in xy]


def pose(key: str, values: list[Any]) -> tuple[float, ...]:
    """Six numbers ``x, y, z, roll, pitch, yaw`` [m, rad]."""
    numbers = tuple(typed(key, v, float) for v in values)
    if len(numbers) != 6:
        raise ConfigError(f'parameter {key!r} must be [x, y, z, roll, pitch, yaw] (6 numbers), '
                          f'got {len(numbers)}')
    return numbers
