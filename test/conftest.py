"""Shared fixtures: the project's humanoid and its parameters."""

from __future__ import annotations

import pytest

from helpers import PARAMS, URDF
from stability_monitor.core import RobotModel, StabilityMonitor, load_params
from stability_monitor.core.params import Params


@pytest.fixture(scope='session')
def params() -> Params:
    return load_params(PARAMS)


@pytest.fixture
def robot() -> RobotModel:
    return RobotModel(URDF)


@pytest.fixture
def monitor(robot: RobotModel, params: Params) -> StabilityMonitor:
    return StabilityMonitor(robot, params)


