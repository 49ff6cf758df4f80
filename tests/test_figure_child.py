"""The sweep's figure process started by the console script before its modules load
(`report.figure_child`, `cli.launch`)."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from halfcar_bringup.report import figure_child
from halfcar_bringup.report import sweep_figures

CLI = [sys.executable, '-m', 'halfcar_bringup.cli']


@pytest.mark.parametrize('argv, draws', [
    (['sweep', '--controllers', 'pid'], True),
    (['sweep', '--no-figures'], False),
    (['sweep', '--no-fig'], False),          # argparse takes the abbreviation
    (['sweep', '--help'], False),
    (['sweep', '-h'], False),
    (['--quiet', 'sweep'], True),
    (['run', '--out', 'sweep'], False),      # the command is the first word, not any word
    (['suite'], False),
    ([], False),
])
def test_which_command_lines_start_the_child_early(argv, draws):
    assert figure_child.draws_figures(argv) is draws


def test_the_early_child_is_the_one_the_figure_process_asks(tmp_path):
    figure_child.start_early(['sweep'])
    early = figure_child._early
    assert early is not None and early.poll() is None
    with sweep_figures.FigureProcess() as drawer:
        assert drawer._proc is early and figure_child.take() is None
    assert early.poll() is not None


def test_an_early_child_nobody_takes_is_ended():
    figure_child.start_early(['sweep'])
    early = figure_child._early
    figure_child.discard()
    assert early.poll() is not None and figure_child.take() is None
    figure_child.start_early(['sweep', '--no-figures'])
    assert figure_child.take() is None


def _marked(mark: str) -> list[int]:
    """The live processes whose environment carries `mark`."""
    out = []
    for d in Path('/proc').iterdir():
        if d.name.isdigit():
            try:
                env = (d / 'environ').read_bytes()
                state = (d / 'stat').read_text().rsplit(')', 1)[1].split()[0]
            except OSError:
                continue
            if f'HALFCAR_TEST_MARK={mark}'.encode() in env and state != 'Z':
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not os.path.isdir('/proc/self'), reason='needs /proc')
@pytest.mark.parametrize('args, says', [
    (['--road', 'sine', '--grid', 'plant_node.sprung_mass=-5'], 'sprung_mass'),   # the study
    (['--grid', 'plant_node.sprung_mass=450'], '--road'),                        # the parser
])
def test_a_sweep_that_fails_to_start_leaves_no_figure_child(tmp_path, args, says):
    """The child starts before the arguments are checked; a refused study ends it."""
    mark = uuid.uuid4().hex
    env = dict(os.environ, HALFCAR_TEST_MARK=mark)
    bad = subprocess.run(CLI + ['sweep', '--controllers', 'pid', '--seeds', '1:1', '--duration',
                                '0.01', '--out', str(tmp_path / 'study'), *args],
                         capture_output=True, text=True, timeout=300, env=env)
    assert bad.returncode == 2 and says in bad.stderr, bad.stderr
    assert _marked(mark) == [] and not (tmp_path / 'study' / 'figures').exists()


@pytest.mark.skipif(not os.path.isdir('/proc/self'), reason='needs /proc')
def test_a_sweep_draws_its_figures_and_leaves_nothing_running(tmp_path):
    mark = uuid.uuid4().hex
    env = dict(os.environ, HALFCAR_TEST_MARK=mark)
    out = tmp_path / 'study'
    done = subprocess.run(CLI + ['sweep', '--controllers', 'pid', 'passive', '--road', 'random',
                                 '--seeds', '1:2',
                                 '--duration', '0.2', '--grid', 'plant_node.sprung_mass=450,500',
                                 '--grid', 'plant_node.unsprung_mass=27,33', '--quiet',
                                 '--out', str(out)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('16 runs in ') and done.stdout.rstrip().endswith('figures/')
    rows = sweep_figures.read_results(out / 'results.csv')
    assert len(rows) == 16 and {r['status'] for r in rows} <= {'ok', 'limit: tyre_lift_front',
                                                                 'limit: tyre_lift_rear'}
    names = sorted(p.name for p in (out / 'figures').iterdir())
    assert names == ['distributions_comfort.png', 'distributions_safety.png',
                     'worst_tyre_load_mass_grid.png']
    assert _marked(mark) == []
