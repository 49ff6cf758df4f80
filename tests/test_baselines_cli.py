"""The field's baselines (skyhook, groundhook, hybrid, LQR, LQG) through the command line."""

import json
from pathlib import Path

import pytest

from halfcar_bringup.cli import main as cli
from halfcar_controller import registry

NEW = ('skyhook', 'groundhook', 'hybrid', 'lqr', 'lqg')


@pytest.mark.parametrize('controller', NEW)
def test_halfcar_run_runs_each_and_acts(controller, tmp_path, capsys):
    status = cli.main(['run', '--controller', controller, '--road', 'bump', '--duration', '1',
                       '--json', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    assert status == 0
    metrics = json.loads(out)
    assert 0.0 < metrics['force_ratio'] <= 1.0   # it commands a force, within the limit
    assert (tmp_path / f'{controller}_bump' / 'metadata.yaml').exists()


def test_compare_has_a_row_for_each(tmp_path, capsys):
    status = cli.main(['compare', '--roads', 'bump', '--controllers', 'passive', *NEW,
                       '--no-figures', '--out', str(tmp_path)])
    capsys.readouterr()
    assert status == 0
    md = (tmp_path / 'metrics.md').read_text()
    for c in NEW:
        assert f'| {c} |' in md, c
    rows = (tmp_path / 'metrics.csv').read_text().splitlines()
    assert {r.split(',')[1] for r in rows[1:]} >= set(NEW)


def test_compare_runs_every_registered_controller_by_default():
    args = cli.build_parser().parse_args(['compare'])
    assert tuple(args.controllers) == tuple(registry.CONTROLLERS)
    assert set(NEW) <= set(args.controllers)


@pytest.mark.parametrize('controller,param,value,words', [
    ('lqr', 'force_weight', '0', ['lqr_node.force_weight', '1e-10']),
    ('lqg', 'road_sigma', '-1', ['lqg_node.road_sigma', '0.1']),
    ('skyhook', 'sky_damping', '-5', ['skyhook_node.sky_damping', '100000']),
    ('groundhook', 'semi_active', 'maybe', ['groundhook_node.semi_active', 'true or false']),
])
def test_a_bad_parameter_is_one_line_naming_it_and_its_range(controller, param, value, words,
                                                            tmp_path, capsys):
    status = cli.main(['run', '--controller', controller, '--road', 'bump', '--quiet',
                       '--out', str(tmp_path), '--set', f'{controller}_node.{param}={value}'])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1, err
    for w in words:
        assert w in err[0], (w, err[0])


def test_the_ros_entry_points_accept_every_registered_controller():
    """run_graph.sh and the launch file list the controllers by name: none may be missing."""
    bringup = Path(__file__).resolve().parents[1] / 'src' / 'halfcar_bringup'
    script = (bringup / 'scripts' / 'run_graph.sh').read_text()
    launch = (bringup / 'launch' / 'halfcar.launch.py').read_text()
    usage = next(line for line in script.splitlines() if 'usage: run_graph.sh --controller {'
                 in line)
    assert set(usage.split('--controller {')[1].split('}')[0].split(',')) == set(
        registry.CONTROLLERS)
    for name in registry.CONTROLLERS:
        assert f"'{name}'" in launch, name
