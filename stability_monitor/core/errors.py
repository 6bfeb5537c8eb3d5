"""The one exception hierarchy of the package."""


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
