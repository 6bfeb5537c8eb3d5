"""The ROS-free core: numpy and Pinocchio only (no rclpy, no message packages, no rosbags)."""

from .errors import (
    ConfigError,
    InputError,
    InputMismatchError,
    ModelError,
    StabilityMonitorError,
)
from .model import RobotModel
from .monitor import MARGIN_POINTS, StabilityMonitor, StabilityResult
from .params import ContactParams, Params, load_params, params_from_flat
from .samples import JointStateSample, OdometrySample, Sample, WrenchSample
from .session import InputSession

__all__ = [
    'MARGIN_POINTS',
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
    'StabilityResult',
    'WrenchSample',
    'load_params',
    'params_from_flat',
]
