"""Parameter-file keys as rcl matches them, and the installed per-node parameter files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from halfcar_bringup.run.param_files import load_params_file
from halfcar_bringup.run.spec import RunSpec
from halfcar_plant.param_keys import key_matches
from halfcar_plant.parameters import PLANT_NODE_PARAMETERS, PLANT_PARAMETERS
from road_profile.parameters import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS

CONFIG = Path(__file__).resolve().parents[1] / 'src' / 'halfcar_bringup' / 'config'


@pytest.mark.parametrize('key,node,hit', [
    ('/**', '/car2/pid_node', True), ('/car2/pid_node', '/car2/pid_node', True),
    ('/**/pid_node', '/car2/pid_node', True), ('/*/pid_node', '/car2/pid_node', True),
    ('/halfcar/pid_node', '/car2/pid_node', False), ('/*/pid_node', '/a/b/pid_node', False),
    ('pid_node', '/car2/pid_node', False), ('pid_node', '/pid_node', True),
    ('/**/pid_node', '/pid_node', True), ('/car2/*', '/car2/plant_node', True),
    ('/car2/**', '/car3/plant_node', False),
])
def test_parameter_file_keys_match_as_rcl_does(key, node, hit):
    assert key_matches(key, node) is hit


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


@pytest.mark.parametrize('name,node,specs', [
    ('plant.yaml', 'plant_node', PLANT_PARAMETERS + PLANT_NODE_PARAMETERS),
    ('road.yaml', 'road_node', ROAD_PARAMETERS + ROAD_NODE_PARAMETERS),
])
def test_installed_node_parameter_files_are_the_spec_tables(name, node, specs):
    """Every parameter but the run's duration once, at its default, under a comment with its
    meaning and range."""
    specs = tuple(s for s in specs if s.name != 'duration')
    path = CONFIG / name
    doc = yaml.safe_load(path.read_text())
    assert list(doc) == [f'/**/{node}']
    values = doc[f'/**/{node}']['ros__parameters']
    assert list(values) == [s.name for s in specs]
    assert values == {s.name: _plain(s.default) for s in specs}
    lines = path.read_text().splitlines()
    for spec in specs:
        at = lines.index(f'    {spec.name}: ' + lines[[ln.split(':')[0].strip() for ln in lines]
                                                      .index(spec.name)].split(': ', 1)[1])
        comment = []
        for ln in reversed(lines[:at]):
            if not ln.startswith('    # '):
                break
            comment.insert(0, ln[6:])
        assert ' '.join(comment) == f'{spec.description}; {spec.allowed()}', spec.name


def test_halfcar_run_takes_the_node_parameter_files_and_they_change_nothing():
    files = [load_params_file(str(CONFIG / name)) for name in ('plant.yaml', 'road.yaml')]
    got = RunSpec.from_sources('pid', 'sine', None, files).node_parameters()
    want = RunSpec.from_sources('pid', 'sine').node_parameters()
    assert got == want
