"""The ROS-free core: numpy and Pinocchio only (no rclpy, no message packages, no rosbags)."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import (
    ConfigError,
    InputError,
    InputMismatchError,
    ModelError,
    StabilityMonitorError,
)
from .params import ContactParams, Params, load_params, params_from_flat
from .samples import JointStateSample, OdometrySample, Sample, WrenchSample

if TYPE_CHECKING:
    from .criteria import GROUND_POINTS
    from .model import RobotModel
    from .monitor import StabilityMonitor
    from .session import InputSession

#: Loaded on first use (Pinocchio and numba): ``stability-monitor --help``, ``play`` and
#: the parameter checks start without them.
_LAZY = {'GROUND_POINTS': 'criteria', 'RobotModel': 'model', 'StabilityMonitor': 'monitor',
         'InputSession': 'session'}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f'.{_LAZY[name]}', __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')

__all__ = [
    'GROUND_POINTS',
    'ConfigError',
    'ContactParams',
    'InputError',
    'InputMismatchError',
    'InputSession',
    'JointStateSample',
    'ModelError',
    'OdometrySample',
    'Params',
    'RobotModel',
    'Sample',
    'StabilityMonitor',
    'StabilityMonitorError',
    'WrenchSample',
    'load_params',
    'params_from_flat',
]
