"""The halfcar command line end to end, as a user runs it."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from halfcar_bags.reader import read_bag

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']


def halfcar(*args, **kw):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=300, **kw)


def test_run_then_metrics_gives_the_same_numbers(tmp_path):
    run = halfcar('run', '--controller', 'passive', '--road', 'sine', '--duration', 1.5,
                  '--out', tmp_path, '--json', '--quiet')
    assert run.returncode == 0, run.stderr
    bag = tmp_path / 'passive_sine'
    assert (bag / 'metadata.yaml').exists()
    printed = json.loads(run.stdout)  # JSON only: the bag line goes to stderr
    assert f'bag: {bag}' in run.stderr
    again = halfcar('metrics', bag, '--json')
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout) == printed
    data = read_bag(bag)
    assert len(data) == 1500
    assert np.all(np.diff(np.round(data.t * 1e9).astype(np.int64)) == 1_000_000)
    # The second, independent reader: mcap's own with the ROS 2 decoder.
    with (bag / 'passive_sine_0.mcap').open('rb') as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    heave = [m.accel.linear.z for _, ch, _, m in decoded if ch.topic == '/halfcar/body/accel']
    state = [list(m.position) for _, ch, _, m in decoded if ch.topic == '/halfcar/state']
    assert len(decoded) == 7 * 1500
    np.testing.assert_array_equal(heave, data.heave_acc)
    np.testing.assert_array_equal(state, data.position)


@pytest.mark.parametrize('args, needle', [
    (['--road', 'gravel'], "'gravel'"),
    (['--controller', 'mpc9'], "'mpc9'"),
    (['--set', 'plant_node.sprung_mass=-500'], 'plant_node.sprung_mass = -500'),
    (['--set', 'plant_node.a=nan'], 'plant_node.a = nan'),
    (['--set', 'road_node.speed=1e9'], 'road_node.speed'),
    (['--set', 'pid_node.force_limit=inf'], 'force_limit'),
    (['--set', 'plant_node.unsprung_mass=[30]'], 'plant_node.unsprung_mass'),
    (['--set', 'road_node.iso_class=Z'], 'road_node.iso_class'),
    (['--set', 'plant_node.spring=1'], 'plant_node.spring is not a parameter'),
    (['--set', 'sprung_mass=1'], 'NODE.PARAM=VALUE'),
    (['--duration', '-1'], 'duration'),
    (['--duration', 'nan'], 'duration'),
])
def test_bad_input_exits_nonzero_with_one_line_and_writes_no_bag(tmp_path, args, needle):
    base = {'--controller': 'pid', '--road': 'bump'}
    full = []
    for k, v in base.items():
        if k not in args:
            full += [k, v]
    proc = halfcar('run', *full, *args, '--out', tmp_path / 'out')
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert 'Traceback' not in proc.stderr
    assert not (tmp_path / 'out').exists() or not any((tmp_path / 'out').iterdir())


def test_out_of_range_message_names_the_allowed_range(tmp_path):
    proc = halfcar('run', '--controller', 'passive', '--road', 'sine',
                   '--set', 'plant_node.sprung_mass=-500', '--out', tmp_path)
    assert 'expected a finite number in [100, 3000]' in proc.stderr


def test_sigint_leaves_a_readable_bag(tmp_path):
    proc = subprocess.Popen(CLI + ['run', '--controller', 'passive', '--road', 'random',
                                   '--duration', '3600', '--out', str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bag = tmp_path / 'passive_random'
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob('.passive_random.partial-*/*.mcap')) and \
            time.monotonic() < deadline:  # written beside the target until finalised
        time.sleep(0.1)
    time.sleep(0.5)  # a 3600 s run takes ~12 s on this machine's compiled core
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert 'interrupted' in err
    data = read_bag(bag)
    assert 100 < len(data) < 3_600_000
    assert np.all(np.diff(data.t) > 0)


def test_replay_open_loop_of_a_recorded_run_is_identical(tmp_path):
    assert halfcar('run', '--controller', 'pid', '--road', 'bump', '--duration', 0.5,
                   '--out', tmp_path, '--quiet').returncode == 0
    proc = halfcar('replay', tmp_path / 'pid_bump', '--controller', 'pid', '--open-loop')
    assert proc.returncode == 0, proc.stderr
    report = dict(line.split(None, 1) for line in proc.stdout.splitlines())
    assert report['identical'] == 'True'
    assert float(report['max_abs_force_difference_front_N']) == 0.0


def test_replay_closed_loop_reproduces_the_recorded_run(tmp_path):
    assert halfcar('run', '--controller', 'pid', '--road', 'bump', '--duration', 0.5,
                   '--out', tmp_path, '--quiet').returncode == 0
    proc = halfcar('replay', tmp_path / 'pid_bump', '--controller', 'pid', '--out', tmp_path)
    assert proc.returncode == 0, proc.stderr
    a = read_bag(tmp_path / 'pid_bump')
    b = read_bag(tmp_path / 'pid_bump_replay_pid')
    assert np.array_equal(a.position, b.position)
    assert np.array_equal(a.force, b.force)


def test_replay_rejects_and_counts_a_non_finite_road_sample(tmp_path):
    from halfcar_bags.writer import BagRecorder
    from halfcar_plant.model import VehicleParams
    from halfcar_plant.plant import Plant

    plant = Plant(VehicleParams())
    bag = tmp_path / 'holed'
    with BagRecorder(bag) as rec:
        for k in range(400):
            z = np.array([0.01, 0.0]) if k >= 100 else np.zeros(2)
            if k == 200:
                z = np.array([np.nan, 0.0])
            rec.record(k * 1e-3, z, np.zeros(2), plant.outputs(np.zeros(2)), plant.x, np.zeros(2))
    proc = halfcar('replay', bag, '--controller', 'passive', '--out', tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert 'rejected 1 non-finite road/profile samples' in proc.stderr
    out = read_bag(tmp_path / 'holed_replay_passive')
    assert len(out) == 400 and np.isfinite(out.position).all()
    assert out.road[200, 0] == 0.01  # the previous sample, held


def test_no_traceback_for_a_missing_bag(tmp_path):
    proc = halfcar('metrics', tmp_path / 'nope')
    assert proc.returncode == 2 and 'no such bag' in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(os.environ.get('HALFCAR_SKIP_SLOW') == '1', reason='HALFCAR_SKIP_SLOW=1')
def test_compare_writes_tables_and_figures(tmp_path):
    proc = halfcar('compare', '--roads', 'bump', '--controllers', 'passive', 'pid',
                   '--out', tmp_path)
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / 'metrics.md').read_text()
    assert '## bump road' in md and '| pid |' in md
    csv = (tmp_path / 'metrics.csv').read_text().splitlines()
    assert csv[0] == 'road,controller,metric,value' and len(csv) > 10
    pngs = sorted(p.name for p in (tmp_path / 'figures').glob('*.png'))
    assert 'bump_heave_acc.png' in pngs and 'bump_force.png' in pngs
    assert (tmp_path / 'pid_bump' / 'metadata.yaml').exists()
