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

if TYPE_CHECKING:
    from .criteria import GROUND_POINTS
    from .model import RobotModel
    from .monitor import StabilityMonitor
    from .params import ContactParams, Params, load_params, params_from_flat
    from .samples import JointStateSample, OdometrySample, Sample, WrenchSample
    from .session import InputSession

#: Loaded on first use (Pinocchio and numba; the parameters and samples: numpy and YAML):
#: ``stability-monitor --help``, ``play`` and the parameter checks start without the
#: first, and ``analyze`` starts its helper processes before any (``cli``).
_LAZY = {'GROUND_POINTS': 'criteria', 'RobotModel': 'model', 'StabilityMonitor': 'monitor',
         'InputSession': 'session', 'ContactParams': 'params', 'Params': 'params',
         'load_params': 'params', 'params_from_flat': 'params',
         'JointStateSample': 'samples', 'OdometrySample': 'samples', 'Sample': 'samples',
         'WrenchSample': 'samples'}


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
