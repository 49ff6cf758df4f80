"""Nothing lost (issue 11): bag targets, locks, SIGKILL and `halfcar recover`."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from halfcar_bags.messages import BagError, BagWarning, TOPICS
from halfcar_bags.reader import read_bag, read_metadata
from halfcar_bags.recover import recover
from halfcar_bags.writer import BagRecorder
from halfcar_plant.field_table import FIELDS_KEY, fields_json
from halfcar_plant.rundata import RunData

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']


def halfcar(*args, **kw):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=300, **kw)


def _wait_for(predicate, timeout=300.0):   # a cold kernel cache: ~1.5 min to compile
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _partial_size(out: Path, name: str) -> int:
    return sum(f.stat().st_size for f in out.glob(f'.{name}.partial-*/*.mcap'))


def _same(a: RunData, b: RunData):
    assert len(a) == len(b)
    for f in fields(RunData):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


def _rosbags_count(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with Reader(bag) as r:
        for conn, _, data in r.messages():
            r_msg = conn.msgtype
            assert r_msg == TOPICS[conn.topic.removeprefix('/halfcar/')]
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def _mcap_ros2_count(bag: Path) -> int:
    (file,) = bag.glob('*.mcap')
    with file.open('rb') as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return sum(1 for _ in reader.iter_decoded_messages())


@pytest.fixture(scope='module')
def killed(tmp_path_factory):
    """A real `halfcar run` killed with SIGKILL once a few chunks are on disk."""
    out = tmp_path_factory.mktemp('killed')
    proc = subprocess.Popen(CLI + ['run', '--controller', 'pid', '--road', 'sine', '--duration',
                                   '120', '--out', str(out), '--quiet'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert _wait_for(lambda: _partial_size(out, 'pid_sine') > 400_000), 'no chunks written'
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return out


def test_sigkill_then_recover_reads_everywhere(killed, tmp_path):
    out = tmp_path / 'k'
    shutil.copytree(killed, out)
    assert not (out / 'pid_sine').exists()  # never renamed into place
    (partial,) = out.glob('.pid_sine.partial-*')
    # the kill lands between two records (no summary: "incomplete bag") or inside one or its
    # header (the scan's damage line: "... cut short ..."); both read up to the last complete
    # chunk
    with pytest.warns(BagWarning, match='incomplete bag|cut short'):
        direct = read_bag(partial)
    assert len(direct) > 500
    proc = halfcar('recover', out / 'pid_sine')
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('recovered ') and len(proc.stdout.splitlines()) == 1
    bag = out / 'pid_sine'
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'pid_sine_0.mcap']
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # a whole bag now
        _same(read_bag(bag), direct)
    counts = _rosbags_count(bag)
    assert set(counts.values()) == {len(direct)} and len(counts) == 7
    assert _mcap_ros2_count(bag) == 7 * len(direct)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 7 * len(direct)
    assert read_metadata(bag)['halfcar.controller'] == 'pid'  # from the file's first record
    metrics = halfcar('metrics', bag, '--json')
    assert metrics.returncode == 0, metrics.stderr
    again = halfcar('recover', out / 'pid_sine')  # the target is taken now
    assert again.returncode == 0 and (out / 'pid_sine_recovered').is_dir(), again.stderr


def test_damaged_chunk_is_named_and_skipped(tmp_path):
    bag = tmp_path / 'run'
    steps = 3000
    block = _block(steps)
    with BagRecorder(bag, custom_data={'k': 'v'}, chunk_size=32 * 1024) as rec:
        rec.write_block(block)
    file = bag / 'run_0.mcap'
    with file.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    victim = chunks[2]
    data = bytearray(file.read_bytes())
    data[victim.chunk_start_offset + victim.chunk_length // 2] ^= 0x10
    file.write_bytes(bytes(data))
    with pytest.warns(BagWarning, match=f'run_0.mcap: damaged: byte {victim.chunk_start_offset}'
                                        r': chunk lost \(CRC mismatch'):
        run = read_bag(bag)
    lost = (victim.message_end_time - victim.message_start_time) // 1_000_000 + 1
    assert len(run) == steps - lost
    report = recover(bag)
    assert report.out == tmp_path / 'run_recovered'
    assert report.damage and report.damage[0][1] == victim.chunk_start_offset
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        _same(read_bag(report.out), run)
    assert read_metadata(report.out) == {'k': 'v', FIELDS_KEY: fields_json()}
    assert sum(_rosbags_count(report.out).values()) == 7 * len(run)
    proc = halfcar('metrics', bag)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'damaged: byte' in lines[0] and 'run_0.mcap' in lines[0], lines


def _block(n: int) -> RunData:
    k = np.arange(n)
    vals = {}
    for f in fields(RunData):
        if f.name == 't':
            vals['t'] = k * 1e-3
        elif f.name in ('heave_acc', 'pitch_acc'):
            vals[f.name] = np.sin(k * 1e-3)
        else:
            w = 4 if f.name in ('position', 'velocity') else 2
            vals[f.name] = np.sin(np.outer(k * 1e-3, np.arange(1, w + 1)))
    return RunData(**vals)


def test_existing_bag_is_refused_without_force_and_kept(tmp_path):
    first = halfcar('run', '--controller', 'passive', '--road', 'bump', '--duration', 0.2,
                    '--out', tmp_path, '--quiet')
    assert first.returncode == 0, first.stderr
    bag = tmp_path / 'passive_bump'
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    again = halfcar('run', '--controller', 'passive', '--road', 'bump', '--duration', 0.3,
                    '--out', tmp_path, '--quiet')
    assert again.returncode == 2
    assert again.stderr.strip().splitlines() == [
        f'halfcar: error: {bag}: a bag exists there: pass --force to replace it']
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    forced = halfcar('run', '--controller', 'passive', '--road', 'bump', '--duration', 0.3,
                     '--out', tmp_path, '--quiet', '--force')
    assert forced.returncode == 0, forced.stderr
    assert len(read_bag(bag)) == 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ['passive_bump']  # no lock (issue 21)


def test_two_concurrent_runs_into_one_target(tmp_path):
    """Real processes: one succeeds, the other refuses with one line."""
    args = ['run', '--controller', 'passive', '--road', 'sine', '--duration', '3600',
            '--out', str(tmp_path), '--quiet']
    a = subprocess.Popen(CLI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:   # the first run lasts far longer than the second takes to start
        assert _wait_for(lambda: any(tmp_path.glob('.passive_sine.partial-*')))
        b = halfcar(*args)
    finally:
        a.send_signal(signal.SIGINT)
        out_a, err_a = a.communicate(timeout=300)
    assert a.returncode == 130, err_a
    assert b.returncode == 2
    assert b.stderr.strip().splitlines() == [
        f'halfcar: error: {tmp_path / "passive_sine"}: another run is writing this bag: '
        'refusing a second writer']
    assert len(read_bag(tmp_path / 'passive_sine')) > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ['passive_sine']  # no lock (issue 21)


def test_lock_refuses_a_second_writer_in_process(tmp_path):
    with BagRecorder(tmp_path / 'x') as rec:
        rec.write_block(_block(5))
        with pytest.raises(BagError, match='another run is writing'):
            BagRecorder(tmp_path / 'x').open()
    assert len(read_bag(tmp_path / 'x')) == 5


def test_bad_bags_are_one_line_errors(tmp_path):
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(BagError, match=r'empty: not a bag \(no metadata.yaml and no .mcap'):
        read_bag(empty)
    bag = tmp_path / 'b'
    with BagRecorder(bag) as rec:
        rec.write_block(_block(20))
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2\n')
    with pytest.raises(BagError, match='metadata.yaml: malformed metadata.yaml'):
        read_bag(bag)
    (bag / 'metadata.yaml').write_text('{}')
    with pytest.raises(BagError, match='no rosbag2_bagfile_information'):
        read_bag(bag)
    with pytest.raises(BagError, match='no such bag'):
        read_bag(tmp_path / 'nothing')
    proc = halfcar('metrics', empty)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('stamps, needle', [
    (np.zeros(50), 'same stamp'),
    (np.r_[np.arange(30), np.arange(20)] * 1e-3, 'go backwards'),
])
def test_stamps_that_do_not_advance_are_refused(tmp_path, stamps, needle):
    block = _block(len(stamps))
    block.t = stamps
    with BagRecorder(tmp_path / 's', chunk_size=4096) as rec:
        rec.write_block(block)
    with pytest.raises(BagError, match=needle):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            read_bag(tmp_path / 's')


def test_wrong_type_on_a_spec_topic_is_named(tmp_path):
    from halfcar_bags.bagfile import BagFile
    d = tmp_path / 'w'
    d.mkdir()
    bag = BagFile(d, 'w')
    for rel, msgtype in TOPICS.items():
        bag.add_topic('/halfcar/' + rel, 'std_msgs/msg/String' if rel == 'state' else msgtype)
    bag.close()
    with pytest.raises(BagError, match="topic /halfcar/state has type 'std_msgs/msg/String'"):
        read_bag(d)


@pytest.mark.ros
@pytest.mark.skipif(shutil.which('ros2') is None,
                    reason='ros2 not on PATH (source /work/shared/ros2-jazzy/activate.sh)')
def test_ros2_bag_info_and_play_read_normal_and_recovered_bags(killed, tmp_path):
    out = tmp_path / 'k'
    shutil.copytree(killed, out)
    assert recover(out / 'pid_sine').out == out / 'pid_sine'
    normal = tmp_path / 'normal'
    with BagRecorder(normal) as rec:
        rec.write_block(_block(500))
    for bag in (normal, out / 'pid_sine'):
        n = len(read_bag(bag))
        info = subprocess.run(['ros2', 'bag', 'info', str(bag)], capture_output=True,
                              text=True, timeout=120)
        assert info.returncode == 0, info.stderr
        assert f'Messages:          {7 * n}' in info.stdout, info.stdout
        assert info.stdout.count(f'Count: {n} ') == 7, info.stdout
        script = ('import sys, rosbag2_py\n'
                  'r = rosbag2_py.SequentialReader()\n'
                  'r.open(rosbag2_py.StorageOptions(uri=sys.argv[1], storage_id="mcap"),\n'
                  '       rosbag2_py.ConverterOptions("cdr", "cdr"))\n'
                  'n = 0\n'
                  'while r.has_next():\n'
                  '    r.read_next(); n += 1\n'
                  'print(n)\n')
        read = subprocess.run(['python3', '-c', script, str(bag)], capture_output=True,
                              text=True, timeout=120, env={**os.environ})
        assert read.returncode == 0, read.stderr
        assert int(read.stdout.split()[-1]) == 7 * n
    play = subprocess.run(['ros2', 'bag', 'play', '--help'], capture_output=True, text=True,
                          timeout=120)
    assert play.returncode == 0 and '--rate' in play.stdout


@pytest.mark.ros
@pytest.mark.skipif(shutil.which('ros2') is None,
                    reason='ros2 not on PATH (source /work/shared/ros2-jazzy/activate.sh)')
def test_ros2_bag_play_into_ros2_bag_record_reads_back(tmp_path):
    """Our bag through `ros2 bag play`, recorded by `ros2 bag record -s mcap`, read by us."""
    src = tmp_path / 'src'
    with BagRecorder(src) as rec:
        rec.write_block(_block(2000))
    topics = ['/halfcar/' + rel for rel in TOPICS]
    recorder = subprocess.Popen(['ros2', 'bag', 'record', '-s', 'mcap', '-o',
                                 str(tmp_path / 'rec'), '--topics', *topics],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
    try:
        assert _wait_for(lambda: (tmp_path / 'rec').exists(), timeout=60)
        time.sleep(2.0)  # discovery
        play = subprocess.run(['ros2', 'bag', 'play', str(src), '--rate', '0.5'],
                              capture_output=True, text=True, timeout=120)
        assert play.returncode == 0, play.stderr
        time.sleep(1.0)
    finally:
        os.killpg(recorder.pid, signal.SIGINT)
        recorder.communicate(timeout=60)
    ref = read_bag(src)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', BagWarning)  # the first messages go to discovery
        got = read_bag(tmp_path / 'rec')
    assert len(got) > 1500
    idx = np.searchsorted(np.round(ref.t * 1e9), np.round(got.t * 1e9))
    _same(got, RunData(**{f.name: getattr(ref, f.name)[idx] for f in fields(RunData)}))


def test_a_target_that_appears_during_the_run_keeps_the_new_bag(tmp_path):
    rec = BagRecorder(tmp_path / 'x').open()
    rec.write_block(_block(10))
    (tmp_path / 'x').write_text('someone else')
    with pytest.raises(BagError, match=r'x: the finished bag could not be moved into place '
                                       r'\(exists and is not a bag directory.*\); it is kept at'):
        rec.close()
    (kept,) = tmp_path.glob('.x.partial-*')
    assert len(read_bag(kept)) == 10 and (tmp_path / 'x').read_text() == 'someone else'


@pytest.mark.parametrize('target', ['/proc/halfcar_bag', '/dev/null/halfcar_bag'])
def test_unwritable_targets_are_one_line_errors(target):
    with pytest.raises(BagError, match=f'{target}: cannot write there'):
        BagRecorder(target).open()
