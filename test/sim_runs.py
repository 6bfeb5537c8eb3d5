"""Simulated runs for the tests: MuJoCo drives the humanoid, a bag is written as a robot
stack would publish it (:class:`~stability_monitor.sim.record.Timing`), ``analyze`` reads
it, and the CSV comes back as columns next to MuJoCo's ground truth."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from helpers import PARAMS
from stability_monitor.analyze import AnalysisSummary, analyze
from stability_monitor.core import load_params
from stability_monitor.core.params import Params
from stability_monitor.sim.humanoid import HumanoidSim
from stability_monitor.sim.record import Recording, Timing, record
from stability_monitor.sim.scenario import Scenario

SENSORS = {'left_foot': 'left_ft_sensor_link', 'right_foot': 'right_ft_sensor_link'}


@dataclass
class Run:
    """A recorded and analysed run."""

    recording: Recording
    rows: list[dict[str, str]]
    bag: Path
    summary: AnalysisSummary

    def col(self, name: str) -> np.ndarray:
        return np.array([float(r[name]) if r[name] else np.nan for r in self.rows])

    def xy(self, prefix: str) -> np.ndarray:
        return np.column_stack([self.col(f'{prefix}_x'), self.col(f'{prefix}_y')])

    def vec(self, prefix: str) -> np.ndarray:
        return np.column_stack([self.col(f'{prefix}_{a}') for a in 'xyz'])

    @property
    def csv_text(self) -> str:
        return self.summary.csv.read_text()

    @property
    def feet_only(self) -> np.ndarray:
        """Samples where only the instrumented feet touch the ground (not fallen)."""
        return self.recording.truth['other_contact_force'][:, 0] < 1e-9

    @property
    def phases(self) -> np.ndarray:
        return np.array(self.recording.phases)


def simulate(folder: Path, scenario: str, *, timing: Timing | None = None,
             params: Params | None = None, storage: str = 'mcap',
             duration: float | None = None, timestep: float = 0.0005,
             push_force: float = 180.0, hand_force: float = 0.0,
             sim_options: dict[str, object] | None = None) -> Run:
    """Record ``scenario`` into ``folder / 'bag'`` and analyse it with ``params``.

    ``sim_options`` go to :class:`HumanoidSim` (``friction``, ``platform``, ``hand``).
    """
    params = params or load_params(PARAMS)
    sim = HumanoidSim(Path(params.robot_description_file), params, sensor_frames=SENSORS,
                      timestep=timestep, **(sim_options or {}))  # type: ignore[arg-type]
    recording = record(sim, Scenario(scenario, sim.joint_names, push_force=push_force,
                                     hand_force=hand_force),
                       folder / 'bag', params, storage=storage, duration=duration,
                       timing=timing)
    summary = analyze(folder / 'bag', params, out_dir=folder / 'out', keep_table=True,
                      write_bag=False, write_plot=False)
    with summary.csv.open() as stream:
        rows = list(csv.DictReader(stream))
    return Run(recording, rows, folder / 'bag', summary)
