"""The one exception hierarchy of the package."""

import traceback
from pathlib import Path


class StabilityMonitorError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(StabilityMonitorError):
    """A parameter is missing, mistyped, out of range or inconsistent with the URDF."""


class ModelError(StabilityMonitorError):
    """The robot description cannot be loaded or lacks a required frame or joint."""


class InputError(StabilityMonitorError):
    """A sample cannot be used: missing joints, NaN, malformed message."""


class InputMismatchError(InputError):
    """The inputs do not fit the model: joints missing from the message, unknown frames.

    Unlike a single bad sample, this repeats for every sample until the configuration or the
    robot software changes; ``analyze`` stops on it.
    """


def describe(err: BaseException) -> str:
    """One line for a report.

    An error of ours is its message; anything else (a bug) gets its type and where it was
    raised (``file.py:line``).
    """
    if isinstance(err, StabilityMonitorError):
        return str(err)
    frames = traceback.extract_tb(err.__traceback__)
    where = f'{Path(frames[-1].filename).name}:{frames[-1].lineno}' if frames else '?'
    return f'{type(err).__name__}: {err} ({where})'
