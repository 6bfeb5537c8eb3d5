"""``<c>.sole_offset``: a contact on any link, the sole placed by the parameters instead of
a frame in the URDF, gives the same numbers."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers import PARAMS
from stability_monitor.analyze import analyze
from stability_monitor.core import ConfigError, load_params
from stability_monitor.core.params import as_flat, params_from_flat


def test_sole_offset_equals_the_urdf_sole_frame(tmp_path: Path) -> None:
    """The project's robot has ``<side>_sole_link`` 8 cm below ``<side>_foot_link`` (a fixed
    joint). The same bag analysed with the contacts on the foot links and the soles
    placed by ``sole_offset`` gives the same CSV, digit for digit."""
    pytest.importorskip('mujoco')
    from sim_runs import simulate

    run = simulate(tmp_path / 'urdf_frame', 'single_support', duration=5.0)
    flat = as_flat(load_params(PARAMS))
    for side in ('left', 'right'):
        flat[f'{side}_foot.frame'] = f'{side}_foot_link'
        flat[f'{side}_foot.sole_offset'] = [0.0, 0.0, -0.08, 0.0, 0.0, 0.0]
    offset = analyze(run.bag, params_from_flat(flat), out_dir=tmp_path / 'offset',
                     write_bag=False, write_plot=False)
    assert offset.csv.read_text() == run.csv_text


def test_sole_offset_is_checked() -> None:
    flat = as_flat(load_params(PARAMS))
    flat['left_foot.sole_offset'] = [0.0, 0.0, -0.08]
    with pytest.raises(ConfigError, match=r"'left_foot.sole_offset' must be \[x, y, z, roll"):
        params_from_flat(flat)
    flat['left_foot.sole_offset'] = [0.0, 0.0, 'down', 0.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match='must be a number'):
        params_from_flat(flat)
