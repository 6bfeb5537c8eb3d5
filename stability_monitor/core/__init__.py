"""The ROS-free core: numpy and Pinocchio only (no rclpy, no message packages, no rosbags)."""

from .criteria import GROUND_POINTS
from .errors import (
    ConfigError,
    InputError,
    InputMismatchError,
    ModelError,
    StabilityMonitorError,
)
from .model import RobotModel
from .monitor import StabilityMonitor
from .params import ContactParams, Params, load_params, params_from_flat
from .samples import JointStateSample, OdometrySample, Sample, WrenchSample
from .session import InputSession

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
