"""Bag writing and reading (halfcar_bags: writer, reader, messages), ROS-free."""

from __future__ import annotations

import shutil
import struct
import tracemalloc
import warnings
from dataclasses import fields

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from halfcar_bags import messages as bagio
from halfcar_bags.reader import iter_blocks, iter_messages, read_bag, read_metadata
from halfcar_bags.messages import StepLayout
from halfcar_bags.writer import BagRecorder
from halfcar_plant.field_table import FIELDS_KEY, fields_json
from halfcar_plant.rundata import RunBuffer, RunData
from halfcar_plant.model import VehicleParams
from halfcar_plant.plant import Plant

N_STEPS = 500  # 0.5 s at 1 kHz
_INF = QosTime(9223372036, 854775807)
QOS = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
          _INF, _INF, QosLiveliness.AUTOMATIC, _INF, False)


class _Tee:
    """Feeds every step to several recorders."""

    def __init__(self, *recorders):
        self.recorders = recorders

    def record(self, *args):
        for r in self.recorders:
            r.record(*args)


def _drive(recorder, n=N_STEPS, fail_at=None, exc=RuntimeError):
    """A closed loop on an inline sine road with a synthetic force, as run_graph steps it."""
    plant = Plant(VehicleParams())
    for k in range(n):
        if k == fail_at:
            raise exc('stop here')
        t = plant.t
        z = 0.01 * np.array([np.sin(2 * np.pi * 2 * t), np.sin(2 * np.pi * 2 * (t - 0.2))])
        z_rate = 0.04 * np.pi * np.array([np.cos(2 * np.pi * 2 * t),
                                          np.cos(2 * np.pi * 2 * (t - 0.2))])
        out = plant.outputs(z)
        u = np.array([800.0 * np.sin(9 * t), -600.0 * np.cos(7 * t)])
        recorder.record(t, z, z_rate, out, plant.x, u)
        plant.step(u, z)


def _record(path, n=N_STEPS, **kw):
    buf = RunBuffer()
    with BagRecorder(path, **kw) as rec:
        _drive(_Tee(rec, buf), n)
    return buf.data()


def _assert_same(run: RunData, ref: RunData, n=None):
    n = len(ref) if n is None else n
    assert len(run) == n
    for f in fields(RunData):
        a, b = getattr(run, f.name), getattr(ref, f.name)[:n]
        assert a.shape == b.shape, f.name
        if f.name == 't':  # k * dt versus stamp / 1e9: equal to the last bit or two
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(a, b, err_msg=f.name)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run'
    ref = _record(path, custom_data={'params': '{"sprung_mass": 500}', 'road': 'sine'})
    return path, ref


def test_layout_is_ros2_bag_record_naming(recorded):
    path, _ = recorded
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'run_0.mcap']


def test_roundtrip_through_read_bag(recorded):
    path, ref = recorded
    _assert_same(read_bag(path), ref)


def test_bytes_equal_rosbags_serializer(recorded, topic_rows):
    """Every recorded payload is what rosbags' serialize_cdr makes of the same message."""
    path, ref = recorded
    rows = topic_rows(ref)
    ts = bagio.typestore()
    seen = {rel: 0 for rel in bagio.TOPICS}
    with Reader(path) as reader:
        for conn, log_time, data in reader.messages():
            rel = conn.topic.removeprefix('/halfcar/')
            k = seen[rel]
            seen[rel] += 1
            expected = bagio.serialize(rel, log_time, rows[rel][k])
            assert bytes(data) == expected
            msg = ts.deserialize_cdr(data, conn.msgtype)
            assert bytes(ts.serialize_cdr(msg, conn.msgtype)) == bytes(data)
    assert set(seen.values()) == {N_STEPS}


def test_message_fields_follow_spec(recorded):
    path, _ = recorded
    msgs = {}
    for topic, _, msg in iter_messages(path):
        msgs.setdefault(topic, msg)
    accel = msgs['/halfcar/body/accel']
    assert accel.header.frame_id == 'body'
    assert accel.accel.linear.x == accel.accel.linear.y == 0.0
    expect = {'road/profile': 'pv', 'body/corners': 'pve', 'suspension/deflection': 'pv',
              'tyre/load': 'pe', 'state': 'pv', 'actuator/force': 'e'}
    for rel, filled in expect.items():
        m = msgs['/halfcar/' + rel]
        names = list(bagio.STATE_JOINTS if rel == 'state' else bagio.JOINT_NAMES)
        assert list(m.name) == names
        assert m.header.frame_id == ''
        for letter, field in zip('pve', ('position', 'velocity', 'effort')):
            assert len(getattr(m, field)) == (len(names) if letter in filled else 0), (rel, field)


def test_mcap_ros2_decoder_reads_values(recorded, topic_rows):
    path, ref = recorded
    rows = topic_rows(ref)
    got = {rel: [] for rel in bagio.TOPICS}
    stamps = {rel: [] for rel in bagio.TOPICS}
    with (path / 'run_0.mcap').open('rb') as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    for _, channel, message, msg in decoded:
        rel = channel.topic.removeprefix('/halfcar/')
        if rel == 'body/accel':
            got[rel].append([msg.accel.linear.z, msg.accel.angular.y])
        else:
            names, filled = bagio.JS_FIELDS[rel]
            got[rel].append(np.concatenate([np.asarray(getattr(msg, f)) for f in filled]))
        stamps[rel].append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        assert message.log_time == message.publish_time == stamps[rel][-1]
    for rel in bagio.TOPICS:
        np.testing.assert_array_equal(np.array(got[rel]), rows[rel], err_msg=rel)
        assert np.all(np.diff(stamps[rel]) == 1_000_000), rel
        assert stamps[rel][0] == 0


def test_metadata_yaml_consistent(recorded):
    path, _ = recorded
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert [f['path'] for f in info['files']] == ['run_0.mcap']
    assert info['message_count'] == 7 * N_STEPS
    assert info['duration']['nanoseconds'] == (N_STEPS - 1) * 1_000_000
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['compression_mode'] == '' and info['compression_format'] == ''
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert list(topics) == ['/halfcar/' + rel for rel in bagio.TOPICS]
    ts = bagio.typestore()
    for rel, msgtype in bagio.TOPICS.items():
        t = topics['/halfcar/' + rel]
        assert t['message_count'] == N_STEPS
        md = t['topic_metadata']
        assert md['type'] == msgtype
        assert md['serialization_format'] == 'cdr'
        assert md['type_description_hash'] == ts.hash_rihs01(msgtype)
        (qos,) = md['offered_qos_profiles']
        assert (qos['reliability'], qos['history'], qos['depth']) == ('reliable', 'keep_last', 10)
    assert read_metadata(path) == {'params': '{"sprung_mass": 500}', 'road': 'sine',
                                   FIELDS_KEY: fields_json()}   # the writer adds its table


def test_mcap_summary_channels_and_crcs(recorded):
    path, _ = recorded
    with (path / 'run_0.mcap').open('rb') as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == 'ros2'
        assert summary.statistics.message_count == 7 * N_STEPS
        assert set(summary.statistics.channel_message_counts.values()) == {N_STEPS}
        assert all(c.compression == 'zstd' for c in summary.chunk_indexes)
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == 'ros2msg' and ch.message_encoding == 'cdr'
            assert b'MSG: std_msgs/Header' in schema.data  # full definitions, dependencies too
            assert 'reliable' in ch.metadata['offered_qos_profiles']
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        assert sum(1 for _ in reader.iter_messages()) == 7 * N_STEPS  # chunk CRCs checked
        (meta,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        embedded = yaml.safe_load(meta.metadata['serialized_metadata'])
        assert embedded['relative_file_paths'] == ['run_0.mcap']
        assert embedded['message_count'] == 7 * N_STEPS


def test_interrupted_recording_is_finalised_and_readable(tmp_path):
    """Ctrl-C inside the run: a shorter bag, finalised and moved into place."""
    path = tmp_path / 'cut'
    buf = RunBuffer()
    with pytest.raises(KeyboardInterrupt):
        with BagRecorder(path, chunk_size=16 * 1024) as rec:
            _drive(_Tee(rec, buf), fail_at=321, exc=KeyboardInterrupt)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['cut']  # no lock file left (issue 21)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 7 * 321
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # a complete bag: no warning
        _assert_same(read_bag(path), buf.data())


def test_failed_run_leaves_no_bag_and_keeps_the_old_one(tmp_path):
    path = tmp_path / 'run'
    old = _record(path, n=30)
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    with pytest.raises(RuntimeError):
        with BagRecorder(path, force=True, chunk_size=16 * 1024) as rec:
            _drive(rec, fail_at=400)
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']  # no lock file left (issue 21)
    _assert_same(read_bag(path), old)
    with pytest.raises(RuntimeError):  # no old bag: nothing at all is left
        with BagRecorder(tmp_path / 'new') as rec:
            _drive(rec, fail_at=5)
    assert not (tmp_path / 'new').exists()


def _complete_steps(mcap_file, cut):
    """Steps in the chunks that end before byte `cut`."""
    with mcap_file.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    return sum((c.message_end_time - c.message_start_time) // 1_000_000 + 1
               for c in chunks if c.chunk_start_offset + c.chunk_length <= cut), chunks


@pytest.mark.parametrize('keep_metadata', [False, True])
def test_truncated_file_reads_complete_chunks(tmp_path, keep_metadata):
    src = tmp_path / 'full'
    ref = _record(src, n=1500, chunk_size=32 * 1024)
    mcap_file = src / 'full_0.mcap'
    data = mcap_file.read_bytes()
    _, chunks = _complete_steps(mcap_file, len(data))
    assert len(chunks) > 4
    third = chunks[3]
    cuts = [third.chunk_start_offset + third.chunk_length // 2,  # inside a chunk
            third.chunk_start_offset + third.chunk_length + 5,  # inside its message index
            chunks[-1].chunk_start_offset + chunks[-1].chunk_length]  # summary gone
    for cut in cuts:
        dst = tmp_path / f'cut{cut}'
        shutil.copytree(src, dst)
        (dst / 'full_0.mcap').write_bytes(data[:cut])
        if not keep_metadata:
            (dst / 'metadata.yaml').unlink()
        n, _ = _complete_steps(mcap_file, cut)
        with pytest.warns(bagio.BagWarning, match='incomplete|cut short'):
            run = read_bag(dst)
        _assert_same(run, ref, n)
        assert 0 < n <= len(ref)
    assert [_complete_steps(mcap_file, c)[0] < len(ref) for c in cuts] == [True, True, False]


def test_bag_from_other_writer_any_namespace(tmp_path, topic_rows):
    """A bag as `ros2 bag record` leaves it: other namespace, extra topics, a gap."""
    ref = RunBuffer()
    _drive(ref, n=50)
    ref = ref.data()
    rows = topic_rows(ref)
    path = tmp_path / 'recorded'
    ts = bagio.typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {rel: w.add_connection('/car2/' + rel, msgtype, typestore=ts,
                                       offered_qos_profiles=[QOS])
                 for rel, msgtype in reversed(bagio.TOPICS.items())}
        clock = w.add_connection('/clock', 'rosgraph_msgs/msg/Clock', typestore=ts)
        for k in range(50):
            ns = k * 1_000_000
            w.write(clock, ns, bytes(ts.serialize_cdr(ts.types['rosgraph_msgs/msg/Clock'](
                clock=ts.types['builtin_interfaces/msg/Time'](sec=0, nanosec=ns)),
                'rosgraph_msgs/msg/Clock')))
            for rel in bagio.TOPICS:
                if rel == 'actuator/force' and k == 17:
                    continue  # a lost command: stamp 17 ms is incomplete
                data = bagio.serialize(rel, ns, rows[rel][k])
                if rel == 'road/profile':  # another node's layout: frame, joint order
                    msg = ts.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
                    msg.header.frame_id = 'map'
                    msg.name = ['rear', 'front']
                    msg.position = msg.position[::-1].copy()
                    msg.velocity = msg.velocity[::-1].copy()
                    data = bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
                w.write(conns[rel], ns + 5000, data)
    with pytest.warns(bagio.BagWarning, match='dropped 1 of 50'):
        run = read_bag(path)
    keep = np.arange(50) != 17
    assert len(run) == 49
    np.testing.assert_array_equal(run.force, ref.force[keep])
    np.testing.assert_array_equal(run.velocity, ref.velocity[keep])
    np.testing.assert_array_equal(run.road, ref.road[keep])  # decoded message by message
    np.testing.assert_array_equal(run.road_rate, ref.road_rate[keep])
    np.testing.assert_allclose(run.t, ref.t[keep], atol=1e-12, rtol=0)


def test_namespace_detection(tmp_path):
    a = tmp_path / 'a'
    _record(a, n=20, namespace='/')
    assert read_bag(a, namespace='/').heave_acc.shape == (20,)
    assert len(read_bag(a)) == 20
    with pytest.raises(ValueError, match='namespace'):
        read_bag(a, namespace='/halfcar')


def test_wrong_shapes_are_refused(tmp_path):
    plant = Plant(VehicleParams())
    out = plant.outputs(np.zeros(2))
    with BagRecorder(tmp_path / 'b') as rec:
        with pytest.raises(ValueError, match='one vehicle'):
            rec.record(0.0, np.zeros(3), np.zeros(2), out, plant.x, np.zeros(2))
        rec.record(0.0, np.zeros(2), np.zeros(2), out, plant.x, np.zeros(2))
    assert len(read_bag(tmp_path / 'b')) == 1


def test_step_layout_matches_serializer_for_random_values(topic_rows):
    rng = np.random.default_rng(3)
    lay = StepLayout({rel: i + 1 for i, rel in enumerate(bagio.TOPICS)})
    ns = np.array([0, 999_999_999, 1_000_000_000, 12_345_678_901])
    ref = RunBuffer()
    _drive(ref, n=len(ns))
    block = ref.data()
    for f in fields(RunData):
        if f.name != 't':
            v = getattr(block, f.name)
            setattr(block, f.name, rng.normal(size=v.shape) * 10.0 ** rng.integers(-6, 6, v.shape))
    block.t = ns / 1e9
    arr, got_ns = lay.fill(block)
    np.testing.assert_array_equal(got_ns, ns)
    rows = topic_rows(block)
    for k, stamp in enumerate(ns):
        expected = b''
        for i, rel in enumerate(bagio.TOPICS):
            payload = bagio.serialize(rel, stamp, rows[rel][k])
            expected += struct.pack('<BQHIQQ', 5, 22 + len(payload), i + 1, 0, stamp,
                                    stamp) + payload
        assert arr[k].tobytes() == expected


def test_a_block_of_two_vehicles_is_refused_naming_the_field(tmp_path):
    ref = RunBuffer()
    _drive(ref, n=3)
    block = ref.data()
    block.force = np.zeros((3, 2, 2))
    with BagRecorder(tmp_path / 'b') as rec, pytest.raises(
            ValueError, match=r'block.force must have shape \(3, 2\), not \(3, 2, 2\)'):
        rec.write_block(block)


def test_any_split_into_blocks_gives_the_same_file(tmp_path):
    """write_block of any block sizes and record step by step write the same bytes."""
    ref = RunBuffer()
    _drive(ref, n=2000)
    ref = ref.data()
    with BagRecorder(tmp_path / 'steps', chunk_size=16 * 1024) as rec:
        _drive(rec, n=2000)
    files = [(tmp_path / 'steps' / 'steps_0.mcap').read_bytes()]
    for sizes in ([2000], [1, 7, 999, 993], [64] * 31 + [16]):
        path = tmp_path / f'b{len(sizes)}' / 'steps'  # same name: same metadata record
        with BagRecorder(path, chunk_size=16 * 1024) as rec:
            i = 0
            for n in sizes:
                rec.write_block(RunData(**{f.name: getattr(ref, f.name)[i:i + n]
                                           for f in fields(RunData)}))
                i += n
        files.append((path / f'{path.name}_0.mcap').read_bytes())
    assert all(f == files[0] for f in files[1:])
    with (tmp_path / 'steps' / 'steps_0.mcap').open('rb') as f:
        assert len(make_reader(f).get_summary().chunk_indexes) > 5


def test_without_the_bulk_path_the_payloads_are_the_same(tmp_path, monkeypatch):
    """Another mcap version without the private names: add_message, same messages."""
    from halfcar_bags import chunks as mcap_blocks
    monkeypatch.setattr(mcap_blocks, '_PRIVATE', mcap_blocks._PRIVATE + ('no_such_name',))
    ref = _record(tmp_path / 'slow', n=300, chunk_size=16 * 1024)
    monkeypatch.undo()
    _record(tmp_path / 'fast', n=300, chunk_size=16 * 1024)
    _assert_same(read_bag(tmp_path / 'slow'), ref)

    def payloads(p):
        with Reader(p) as r:
            return [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
    assert payloads(tmp_path / 'slow') == payloads(tmp_path / 'fast')


def test_blocks_are_chunk_sized(recorded, tmp_path):
    ref = _record(tmp_path / 'long', n=3000, chunk_size=32 * 1024)
    blocks = list(iter_blocks(tmp_path / 'long'))
    assert len(blocks) > 5 and max(len(b) for b in blocks) < 100
    _assert_same(read_bag(tmp_path / 'long'), ref)


def test_memory_stays_flat(tmp_path):
    """Writing keeps one chunk (and one in flight); only the summary's chunk index grows."""
    plant = Plant(VehicleParams())
    z = np.zeros(2)
    out = plant.outputs(z)
    tracemalloc.start()
    try:
        with BagRecorder(tmp_path / 'long', chunk_size=64 * 1024) as rec:
            for k in range(2000):
                rec.record(k * 1e-3, z, z, out, plant.x, z)
            early, chunks_early = tracemalloc.get_traced_memory()[0], rec._bag.writer.written_chunks
            for k in range(2000, 10000):
                rec.record(k * 1e-3, z, z, out, plant.x, z)
            late, chunks_late = tracemalloc.get_traced_memory()[0], rec._bag.writer.written_chunks
    finally:
        tracemalloc.stop()
    chunks = chunks_late - chunks_early
    assert chunks > 100
    # about 8 MB of messages went by; what stays is ~1 kB of chunk index per chunk
    assert late - early < 150_000 + 1_500 * chunks, (late - early, chunks)


def test_hard_kill_leaves_complete_chunks(tmp_path):
    """SIGKILL mid-run: no metadata.yaml, no footer; every flushed chunk stays readable."""
    import os
    import signal
    import subprocess
    import sys
    script = (
        'import os, signal, numpy as np\n'
        'from halfcar_bags.writer import BagRecorder\n'
        'from halfcar_plant.model import VehicleParams\n'
        'from halfcar_plant.plant import Plant\n'
        'p = Plant(VehicleParams()); z = np.zeros(2); out = p.outputs(z)\n'
        f'rec = BagRecorder({str(tmp_path / "killed")!r}, chunk_size=16 * 1024,\n'
        '                  custom_data={"run": "killed"}).open()\n'
        'for k in range(1000):\n'
        '    rec.record(k * 1e-3, z + k, z, out, p.x, z)\n'
        'os.kill(os.getpid(), signal.SIGKILL)\n')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    assert not (tmp_path / 'killed').exists()  # never renamed into place
    (bag,) = tmp_path.glob('.killed.partial-*')
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(bagio.BagWarning, match='incomplete'):
        run = read_bag(bag)
    assert 500 < len(run) < 1000  # all but the chunk being filled
    np.testing.assert_array_equal(run.road[:, 0], np.arange(len(run)))
    assert os.path.getsize(bag / 'killed_0.mcap') > 0
    # from the record at the file's start
    assert read_metadata(bag) == {'run': 'killed', FIELDS_KEY: fields_json()}


def test_whole_step_fast_path_equals_message_by_topic_decoding(tmp_path, monkeypatch):
    from halfcar_bags import messages as bag_layout
    ref = _record(tmp_path / 'b', n=1200, chunk_size=16 * 1024)
    fast = read_bag(tmp_path / 'b')
    monkeypatch.setattr(bag_layout.StepLayout, 'read', lambda self, data: None)
    per_topic = read_bag(tmp_path / 'b')
    monkeypatch.setattr(bag_layout.TopicLayout, 'decode', lambda self, buf, starts: None)
    one_by_one = read_bag(tmp_path / 'b')  # rosbags deserialises every message
    for run in (fast, per_topic, one_by_one):
        _assert_same(run, ref)


def test_same_messages_and_metadata_as_the_old_writer(tmp_path):
    """The file bytes differ from the hand-written MCAP layer's (docs/bags.md); this does not."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))
    import baseline_bagio as old
    buf = RunBuffer()
    (tmp_path / 'old').mkdir()
    (tmp_path / 'new').mkdir()
    custom = {'halfcar.road': 'sine'}
    with old.BagRecorder(tmp_path / 'old' / 'run',   # the old writer stores no field table
                         custom_data={**custom, FIELDS_KEY: fields_json()}) as a, \
            BagRecorder(tmp_path / 'new' / 'run', custom_data=custom) as b:
        _drive(_Tee(a, b, buf), n=1500)

    def content(path):
        with (path / 'run_0.mcap').open('rb') as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            channels = sorted((c.topic, c.message_encoding, dict(c.metadata),
                               summary.schemas[c.schema_id].name,
                               summary.schemas[c.schema_id].encoding,
                               summary.schemas[c.schema_id].data)
                              for c in summary.channels.values())
            messages = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                        for _, ch, m in reader.iter_messages(log_time_order=False)]
            header = reader.get_header().profile
        info = yaml.safe_load((path / 'metadata.yaml').read_text())
        info['rosbag2_bagfile_information'].pop('ros_distro')
        return channels, messages, header, info
    assert content(tmp_path / 'old' / 'run') == content(tmp_path / 'new' / 'run')
    assert (tmp_path / 'old' / 'run' / 'run_0.mcap').read_bytes() != \
        (tmp_path / 'new' / 'run' / 'run_0.mcap').read_bytes()


def test_reading_blocks_keeps_memory_flat(tmp_path):
    """A bag 10 times longer is read in blocks in about the same peak memory."""
    def peak(n):
        k = np.arange(n)
        vals = {f.name: np.sin(np.outer(k * 1e-3, np.arange(1, 5 if f.name in (
            'position', 'velocity') else 3))) for f in fields(RunData)}
        vals['t'] = k * 1e-3
        vals['heave_acc'] = vals['pitch_acc'] = np.cos(k * 1e-3)
        path = tmp_path / f'n{n}'
        with BagRecorder(path) as rec:
            rec.write_block(RunData(**vals))
        del vals
        tracemalloc.start()
        try:
            steps = sum(len(b) for b in iter_blocks(path))
            return tracemalloc.get_traced_memory()[1], steps
        finally:
            tracemalloc.stop()
    (short, n_short), (long_, n_long) = peak(6_000), peak(60_000)
    assert (n_short, n_long) == (6_000, 60_000)
    assert long_ < 1.2 * short, (short, long_)
