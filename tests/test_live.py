"""``halfcar run --live``: a real WebSocket client against the Foxglove server of a run."""

import base64
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

websockets_sync = pytest.importorskip('websockets.sync.client')

HALFCAR = [sys.executable, '-m', 'halfcar_bringup.cli.main']
TOPIC = '/halfcar/body/accel'
SUBPROTOCOL = 'foxglove.sdk.v1'


def start_live(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, int]:
    """Start a live run; returns the process and the port it printed."""
    proc = subprocess.Popen([*HALFCAR, 'run', '--controller', 'passive', '--road', 'sine',
                             '--out', str(tmp_path), '--quiet', '--live', '0', *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        m = re.search(r'ws://127\.0\.0\.1:(\d+)', line)
        if m:
            return proc, int(m.group(1))
    proc.kill()
    raise AssertionError(f'no live address printed: {proc.communicate()}')


def subscribe(ws, topic: str) -> dict:
    """Read serverInfo and advertise, subscribe to `topic`; returns its channel."""
    channels = {}
    deadline = time.monotonic() + 10
    while topic not in channels and time.monotonic() < deadline:
        msg = json.loads(ws.recv(timeout=10))
        if msg['op'] == 'advertise':
            channels.update({c['topic']: c for c in msg['channels']})
    channel = channels[topic]
    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 1, 'channelId':
                                                              channel['id']}]}))
    return channel


def bag_messages(bag: Path, topic: str) -> tuple[dict[int, bytes], str]:
    """log time [ns] -> CDR payload of `topic`, and its schema text, from the bag's MCAP file."""
    out, schema_text = {}, ''
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            out[message.log_time] = message.data
            schema_text = schema.data.decode()
    return out, schema_text


def test_live_client_receives_the_bags_messages_at_the_paced_rate(tmp_path):
    rate = 2.0
    proc, port = start_live(tmp_path, '--rate', str(rate), '--duration', '8')
    arrivals, stamps, payloads = [], [], []
    try:
        with websockets_sync.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                     max_size=None) as ws:
            channel = subscribe(ws, TOPIC)
            assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
            assert channel['schemaName'] == 'geometry_msgs/msg/AccelStamped'
            while True:
                try:
                    frame = ws.recv(timeout=20)
                except Exception:  # the run ended and the server closed the connection
                    break
                if isinstance(frame, bytes) and frame[0] == 1:
                    _, sub_id, log_time = struct.unpack_from('<BIQ', frame)
                    assert sub_id == 1
                    arrivals.append(time.monotonic())
                    stamps.append(log_time)
                    payloads.append(frame[13:])
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err

    recorded, schema_text = bag_messages(tmp_path / 'passive_sine', TOPIC)
    assert channel['schema'] == schema_text
    assert len(recorded) == 8000
    assert len(stamps) >= 0.9 * len(recorded), f'{len(stamps)} of {len(recorded)} received'
    assert np.all(np.diff(stamps) == 1_000_000), 'the live stream skipped or repeated a sample'
    assert all(p == recorded[s] for s, p in zip(stamps, payloads))

    ts = get_typestore(Stores.ROS2_JAZZY)
    for s, p in list(zip(stamps, payloads))[::397]:
        live = ts.deserialize_cdr(p, 'geometry_msgs/msg/AccelStamped')
        bag = ts.deserialize_cdr(recorded[s], 'geometry_msgs/msg/AccelStamped')
        assert (live.header.stamp.sec * 10**9 + live.header.stamp.nanosec) == s
        assert live.header.frame_id == bag.header.frame_id == 'body'
        assert live.accel.linear.z == bag.accel.linear.z
        assert live.accel.angular.y == bag.accel.angular.y

    # rate: sim seconds per wall second, a least-squares slope over >= 2 s of arrivals
    arr = np.asarray(arrivals)
    sim = np.asarray(stamps) * 1e-9
    keep = (arr > arr[0] + 0.25) & (arr < arr[-1] - 0.25)
    assert arr[keep][-1] - arr[keep][0] >= 2.0
    slope = np.polyfit(arr[keep], sim[keep], 1)[0]
    print(f'received {len(stamps)} of {len(recorded)}; paced at {slope:.4f} x real time over '
          f'{arr[keep][-1] - arr[keep][0]:.2f} s')
    assert slope == pytest.approx(rate, rel=0.05), f'paced at {slope:.3f} x real time'


def test_ctrl_c_while_waiting_for_a_client_stops_run_and_server(tmp_path):
    proc, port = start_live(tmp_path)
    try:
        line = proc.stderr.readline()
        assert 'waiting for a client' in line
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert 'Traceback' not in err
    assert (tmp_path / 'passive_sine' / 'metadata.yaml').exists()
    with pytest.raises(OSError):
        websockets_sync.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                open_timeout=2)


@pytest.mark.parametrize('args, expected', [
    (['--live', '70000'], "'70000' is not allowed: expected a TCP port 0 to 65535"),
    (['--live', '0', '--rate', '0'], "'0' is not allowed: expected a number > 0"),
    (['--rate', '2'], '--rate paces the live view: give --live too'),
])
def test_bad_live_arguments_are_one_line(tmp_path, capsys, args, expected):
    from halfcar_bringup.cli.main import main

    try:
        rc = main(['run', '--controller', 'passive', '--road', 'sine', '--out', str(tmp_path),
                   *args])
    except SystemExit as stop:  # argparse's own errors
        rc = stop.code
    err = capsys.readouterr().err
    assert rc == 2
    assert expected in err
    assert len(err.strip().splitlines()) == 1, err


def test_every_topic_encodes_to_the_bags_bytes(tmp_path):
    from halfcar_bags.reader import read_bag
    from halfcar_bringup.cli.main import main
    from halfcar_bringup.report.live import _Encoder
    from halfcar_plant.topics import TOPICS

    assert main(['run', '--controller', 'pid', '--road', 'bump', '--duration', '0.3', '--out',
                 str(tmp_path), '--quiet']) == 0
    bag = tmp_path / 'pid_bump'
    run = read_bag(bag)
    rows = {k: getattr(run, k) for k in ('road', 'road_rate', 'heave_acc', 'pitch_acc',
                                         'corner_pos', 'corner_vel', 'corner_acc', 'deflection',
                                         'deflection_rate', 'tyre_deflection', 'tyre_load',
                                         'position', 'velocity', 'force')}
    for rel in TOPICS:
        recorded, _ = bag_messages(bag, f'/halfcar/{rel}')
        enc = _Encoder(rel)
        stamps = sorted(recorded)
        assert len(stamps) == len(run) == 300
        for i in (0, 1, 150, 299):
            assert enc.encode(stamps[i], rows, i) == recorded[stamps[i]], rel
            assert enc.reference(stamps[i], rows, i) == recorded[stamps[i]], rel


def test_ctrl_c_mid_stream_ends_the_run_the_bag_and_the_stream(tmp_path):
    proc, port = start_live(tmp_path, '--duration', '30')
    got = 0
    try:
        with websockets_sync.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                     max_size=None) as ws:
            subscribe(ws, TOPIC)
            while got < 300:
                frame = ws.recv(timeout=20)
                got += isinstance(frame, bytes) and frame[0] == 1
            proc.send_signal(signal.SIGINT)
            closed = False
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                try:
                    ws.recv(timeout=20)
                except Exception:  # the server went away with the run
                    closed = True
                    break
            assert closed
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert 'interrupted after' in err and 'Traceback' not in err
    recorded, _ = bag_messages(tmp_path / 'passive_sine', TOPIC)
    assert got <= len(recorded) < 30000


class FakeChannel:
    def __init__(self):
        self.logged = []

    def has_sinks(self):
        return True

    def log(self, data, log_time):
        self.logged.append((log_time, data))

    def close(self):
        pass


class FakeServer:
    port = 0

    def broadcast_time(self, ns):
        pass

    def stop(self):
        pass


def test_blocks_and_steps_publish_the_same_messages():
    """The block interface of the merged graph (write_block) and the per-step one agree."""
    from halfcar_bringup.report.live import LiveView
    from halfcar_plant.rundata import RunBuffer
    from halfcar_bringup.run.runner import Sinks, run
    from halfcar_bringup.run.spec import RunSpec
    from halfcar_plant.topics import TOPICS

    spec = RunSpec.from_sources('ipid', 'bump', 0.05)
    views = []
    for _ in range(2):
        v = LiveView(0, rate=1000.0, wait=False)
        v.server, v.channels = FakeServer(), {rel: FakeChannel() for rel in TOPICS}
        views.append(v)
    buffer = RunBuffer()

    class Both:
        def record(self, *args):
            buffer.record(*args)
            views[0].record(*args)

    run(spec, Sinks(extra=(Both(),)))
    data = buffer.data()
    views[1].write_block(data)
    for rel in TOPICS:
        a, b = views[0].channels[rel].logged, views[1].channels[rel].logged
        assert len(a) == len(b) == 50 and a == b, rel


# -- issue 21: a client that never reads, a signal while waiting, the SDK's log lines -----------

def ws_frame(payload: bytes, opcode: int = 1) -> bytes:
    """One masked client-to-server WebSocket frame (RFC 6455 section 5.2)."""
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 1 << 16:
        head += bytes([0x80 | 126]) + struct.pack('>H', n)
    else:
        head += bytes([0x80 | 127]) + struct.pack('>Q', n)
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def stalled_client(port: int, topics: int = 7) -> socket.socket:
    """A raw client that shakes hands, subscribes to `topics` channels and never reads again.

    Its receive buffer is the smallest the kernel allows, so the server's send queue fills
    within a second or two of streaming.
    """
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)
    s.settimeout(10)
    s.connect(('127.0.0.1', port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
               f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
               f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n'
               ).encode())
    seen, ids = b'', []
    deadline = time.monotonic() + 10
    while len(ids) < topics and time.monotonic() < deadline:
        seen += s.recv(1 << 16)
        m = re.search(rb'"op":"advertise","channels":\[(.*?)\]\}', seen)
        if m:
            ids = [int(i) for i in re.findall(rb'"id":(\d+)', m.group(1))]
    assert len(ids) >= topics, seen[:300]
    subs = [{'id': i + 1, 'channelId': c} for i, c in enumerate(ids[:topics])]
    s.sendall(ws_frame(json.dumps({'op': 'subscribe', 'subscriptions': subs}).encode()))
    return s


@pytest.mark.parametrize('signalled', [None, signal.SIGINT, signal.SIGTERM],
                         ids=['to_the_end', 'sigint', 'sigterm'])
def test_a_client_that_never_reads_does_not_hold_the_command(tmp_path, signalled):
    """Before issue 21 the server's stop() waited for ever to send its Close frame to a client
    whose socket was full, with the main thread inside the SDK: Ctrl-C and SIGTERM did nothing."""
    # 1 s of streaming to the end, or 10 s cut at 3 s by the signal
    proc, port = start_live(tmp_path, '--duration', '200' if signalled else '20', '--rate', '20')
    client = None
    try:
        assert 'waiting for a client' in proc.stderr.readline()
        client = stalled_client(port)
        time.sleep(3)              # the stream runs; the client's socket fills and stays full
        if signalled:
            proc.send_signal(signalled)
        sent = time.monotonic()
        try:
            out, err = proc.communicate(timeout=20 if signalled else 60)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(f'the command did not end: {err}') from None
        took = time.monotonic() - sent
    finally:
        proc.kill()
        if client is not None:
            client.close()
    print(f'ended {took:.2f} s after {signalled.name if signalled else "the stall"}:\n{err}')
    assert proc.returncode == (128 + signalled if signalled else 0), err
    assert 'Traceback' not in err
    dropped = [x for x in err.splitlines() if 'stopped reading' in x]
    assert len(dropped) == 1 and dropped[0].startswith('live: '), err
    assert (tmp_path / 'passive_sine' / 'metadata.yaml').exists()
    if signalled:
        assert took < 10, f'{took:.1f} s from {signalled.name} to the exit'


def test_sigint_while_waiting_for_a_client_of_a_one_block_run_is_acted_on(tmp_path):
    """A run of one block: the block is computed before the view waits, so the signal came
    too late for the graph's next check; it exited 0 as a finished run (issue 21)."""
    proc, port = start_live(tmp_path, '--duration', '1')
    try:
        assert 'waiting for a client' in proc.stderr.readline()
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert 'interrupted after 1000 steps' in err and 'Traceback' not in err


SDK_LOGS = f"""
import sys, time
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_live import stalled_client, ws_frame
from halfcar_bringup.report.live import LiveView

view = LiveView(0, wait=False).start()
client = stalled_client(view.port, topics=1)
client.sendall(ws_frame(b'{{"op": "no such op"}}'))
client.sendall(ws_frame(b'not json'))
time.sleep(1)
view.close()
"""


def test_the_sdks_log_lines_are_halfcar_warnings():
    """The SDK logs through Python's logging; unconfigured, its lines came out bare."""
    proc = subprocess.run([sys.executable, '-c', SDK_LOGS], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    sdk = [x for x in proc.stderr.splitlines() if not x.startswith('live: ')]
    assert len(sdk) == 2 and all('Invalid message' in x for x in sdk), proc.stderr
    assert all(x.startswith('halfcar: warning: live: ') and x.endswith('(foxglove)')
               for x in sdk), proc.stderr
