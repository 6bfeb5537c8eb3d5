"""Parameter validation: every bad input is refused with a message naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from helpers import PARAMS, URDF
from stability_monitor.core import ConfigError, RobotModel, StabilityMonitor, load_params
from stability_monitor.core.params import flatten, params_from_flat, ros_parameters


def _flat() -> dict:
    return ros_parameters(yaml.safe_load(PARAMS.read_text()))


def test_project_parameter_file_loads() -> None:
    params = load_params(PARAMS)
    assert Path(params.robot_description_file).resolve() == URDF.resolve()
    assert [c.name for c in params.contacts] == ['left_foot', 'right_foot']
    assert params.contact('left_foot').sole_vertices[0] == (0.14, 0.06)


@pytest.mark.parametrize(('change', 'message'), [
    ({'gravty': 9.81}, "unknown parameter 'gravty' (did you mean 'gravity'?)"),
    ({'left_foot.frme': 'x'},
     "unknown parameter 'left_foot.frme' (did you mean 'left_foot.frame'?)"),
    ({'hand.frame': 'x'}, "'hand' is not listed in contacts"),
    ({'gravity': 'strong'}, "parameter 'gravity' must be a number"),
    ({'gravity': -1.0}, "parameter 'gravity' must be positive"),
    ({'wrench_timeout': 0.0}, "parameter 'wrench_timeout' must be positive"),
    ({'left_foot.sole_vertices': [0.1, 0.0, 0.0, 0.1]},
     "parameter 'left_foot.sole_vertices' must list at least 3 vertices"),
    ({'left_foot.sole_vertices': [0.0, 0.0, 1.0, 0.0, 0.2, 0.2, 0.0, 1.0, 1.0, 1.0]},
     "parameter 'left_foot.sole_vertices' must be a strictly convex polygon"),
    ({'left_foot.contact_force_threshold': -5.0},
     "parameter 'left_foot.contact_force_threshold' must be positive"),
    ({'left_foot.support': 'yes'}, "parameter 'left_foot.support' must be true or false"),
    ({'base.source': 'imu'}, "parameter 'base.source' must be one of odometry, stance_foot"),
    ({'contacts': []}, "parameter 'contacts' must name at least one contact"),
    ({'contact_release_ratio': 1.5}, "parameter 'contact_release_ratio' must be positive and"),
    ({'publish_every': 0}, "parameter 'publish_every' must be at least 1"),
])
def test_bad_parameters_are_named(change: dict, message: str) -> None:
    flat = _flat()
    flat.update(change)
    with pytest.raises(ConfigError) as info:
        params_from_flat(flat)
    assert message in str(info.value)


def test_missing_contact_key() -> None:
    flat = _flat()
    del flat['right_foot.frame']
    with pytest.raises(ConfigError, match=r"missing parameter 'right_foot\.frame'"):
        params_from_flat(flat)


def test_clockwise_sole_is_reordered() -> None:
    flat = _flat()
    flat['left_foot.sole_vertices'] = [0.14, -0.06, -0.10, -0.06, -0.10, 0.06, 0.14, 0.06]
    params = params_from_flat(flat)
    vertices = params.contact('left_foot').sole_vertices
    area = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1)
               in zip(vertices, vertices[1:] + vertices[:1], strict=True))
    assert area > 0


def test_frames_are_checked_against_the_urdf() -> None:
    flat = _flat()
    flat['left_foot.frame'] = 'left_sole'
    with pytest.raises(ConfigError, match=r"'left_foot\.frame' 'left_sole' is not a frame"):
        StabilityMonitor(RobotModel(URDF), params_from_flat(flat))
    flat = _flat()
    flat['base.frame'] = 'left_foot_link'
    with pytest.raises(ConfigError, match='must be rigidly attached to the root link'):
        StabilityMonitor(RobotModel(URDF), params_from_flat(flat))


def test_parameter_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        load_params(tmp_path / 'absent.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('stability_monitor: [unclosed')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_params(bad)
    other = tmp_path / 'other.yaml'
    other.write_text('some_node:\n  ros__parameters: {gravity: 9.81}\n')
    with pytest.raises(ConfigError, match="no section for node 'stability_monitor'"):
        load_params(other)


def test_environment_variables_expand(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    document = yaml.safe_load(PARAMS.read_text())
    document['stability_monitor']['ros__parameters']['robot_description_file'] = \
        '${SM_TEST_URDF_DIR}/sm_humanoid.urdf'
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(ConfigError, match='SM_TEST_URDF_DIR is not set'):
        load_params(path)
    monkeypatch.setenv('SM_TEST_URDF_DIR', str(URDF.parent))
    assert load_params(path).robot_description_file == str(URDF.parent / 'sm_humanoid.urdf')


def test_flatten_and_wildcard_section() -> None:
    assert flatten({'a': {'b': 1, 'c': {'d': 2}}, 'e': 3}) == {'a.b': 1, 'a.c.d': 2, 'e': 3}
    merged = ros_parameters({'/**': {'ros__parameters': {'gravity': 9.0}},
                             'stability_monitor': {'ros__parameters': {'gravity': 9.5}}})
    assert merged == {'gravity': 9.5}


def test_readme_parameter_table_is_the_table() -> None:
    """The README's parameter table is generated from the one table of parameters."""
    from helpers import ROOT
    from stability_monitor.core.params import markdown_table

    readme = (ROOT / 'README.md').read_text()
    assert markdown_table() in readme, 'regenerate it: python -c "from stability_monitor.' \
        'core.params import markdown_table; print(markdown_table())"'


def test_every_parameter_round_trips_through_its_flat_form() -> None:
    """as_flat(params) is a valid parameter set giving the same parameters, and it names
    every key of the table (the node declares exactly these)."""
    from stability_monitor.core.params import CONTACT_PARAMETERS, PARAMETERS, as_flat

    params = load_params(PARAMS)
    flat = as_flat(params)
    assert params_from_flat(flat) == params
    names = [c.name for c in params.contacts]
    assert set(flat) == {p.key for p in PARAMETERS} | {
        f'{n}.{p.key}' for n in names for p in CONTACT_PARAMETERS}
    assert params_from_flat({**_flat(), 'markers_rate': 5.0}).markers_rate == 5.0
