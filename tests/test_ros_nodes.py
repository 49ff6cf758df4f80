"""The ROS 2 node graph on a real Jazzy (rclpy, ros2 run/launch/param/bag): issue 7.

Needs a sourced ROS 2 Jazzy and this workspace built and sourced (``colcon build
--symlink-install; source install/local_setup.bash``); skipped, with the reason,
where rclpy cannot be imported, and a failure under ``HALFCAR_REQUIRE_ROS=1`` (CI's
ROS leg).  Every check is on counts, stamps and bytes, never on timing:

* in one process (nodes on one `LeanLoop`): lockstep on 3 roads x 4 controllers
  equals the embedded graph bit for bit; a realtime run stamps road and plant alike;
  a gain set to its current value keeps the controller, a new one rebuilds it, an
  out-of-range one is refused with its range (also through ``ros2 param set``);
* the payloads the nodes publish raw (`ros_wire`) are rclpy's serialisation and the
  bag's bytes; a message in another layout goes through the full deserialiser;
* run_graph.sh (road, controller, plant, ros2 bag record): every payload of the bag
  is byte-identical to ``halfcar run``'s, with two busy loops competing for the cores;
  ``halfcar metrics`` of it equals the embedded run's;
* SIGINT and SIGTERM of run_graph.sh and of the launch file leave finalised bags and
  no process behind;
* a realtime controller leaving: the watchdog trips, a standby activated after it takes
  over, the bag shows the gap and the handover.
"""

from __future__ import annotations

import functools
import json
import math
import os
import random
import re
import shutil
import signal
import struct
import subprocess
import sys
import sysconfig
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip(
    'rclpy', reason='rclpy is not importable: these tests need a sourced ROS 2 Jazzy '
    '(the node layer is checked without ROS in test_node_layer_static.py)')

from geometry_msgs.msg import AccelStamped  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from halfcar_bags import messages as bag_layout  # noqa: E402
from halfcar_bringup.run.ros_params import RECORDED_TOPICS, run_parameters  # noqa: E402
from halfcar_bringup.run.ros_params import write_parameters_file  # noqa: E402
from halfcar_bringup.run.runner import Sinks, run  # noqa: E402
from halfcar_bringup.run.spec import RunSpec  # noqa: E402
from halfcar_bringup.swap import Swapper  # noqa: E402
from halfcar_controller.controller_node import ControllerNode  # noqa: E402
from halfcar_plant import ros_wire  # noqa: E402
from halfcar_plant.lean_loop import LeanLoop, topic_qos  # noqa: E402
from halfcar_plant.parameters import ParameterError  # noqa: E402
from halfcar_plant.plant import step_ns  # noqa: E402
from halfcar_plant.plant_node import PlantNode  # noqa: E402
from halfcar_plant.stamps import stamp_ns  # noqa: E402
from road_profile.road_node import RoadNode  # noqa: E402

pytestmark = pytest.mark.ros

NAMESPACE = '/halfcar_test'
TYPES = {topic: (AccelStamped if topic == 'body/accel' else JointState)
         for topic in RECORDED_TOPICS}
ROOT = Path(__file__).resolve().parents[1]


class Recorder(Node):
    """Every message of the seven topics by stamp; a second copy of a stamp is counted."""

    def __init__(self):
        super().__init__('test_recorder')
        self.messages = {topic: {} for topic in RECORDED_TOPICS}
        self.duplicates = 0
        self.subs = [self.create_subscription(TYPES[topic], topic,
                                              functools.partial(self.callback, topic),
                                              topic_qos())
                     for topic in RECORDED_TOPICS]

    def callback(self, topic, msg):
        ns = stamp_ns(msg.header.stamp)
        if ns in self.messages[topic]:
            self.duplicates += 1
        self.messages[topic][ns] = msg


@pytest.fixture
def ros(tmp_path):
    """``start(params)``: rclpy.init with `params` as the process's --params-file."""
    domain = random.randint(30, 100)   # keep other ROS graphs (and their /clock) away

    def start(params):
        path = write_parameters_file(tmp_path / 'params.yaml', params, NAMESPACE)
        rclpy.init(args=['test_ros_nodes', '--ros-args', '-r', f'__ns:={NAMESPACE}',
                         '--params-file', str(path)], domain_id=domain)

    yield start
    rclpy.try_shutdown()


def spin_until(loop, condition, timeout=120.0, plant=None):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, 'timed out'
        wait = 0.05 if plant is None else plant.poll(time.monotonic())
        loop.spin_once(min(wait, 0.05))


def run_in_process(params, controller, seconds_after=0.3):
    nodes = [RoadNode(), ControllerNode(controller), PlantNode(), Recorder()]
    road, ctrl, plant, rec = nodes
    loop = LeanLoop(nodes)
    try:
        spin_until(loop, lambda: plant.done, plant=plant)
        plant.flush()
        end = time.monotonic() + seconds_after
        spin_until(loop, lambda: time.monotonic() > end)
    finally:
        for node in nodes:
            node.destroy_node()
    return plant, rec


def _stack(msgs, stamps, field):
    return np.array([list(getattr(msgs[ns], field)) for ns in stamps], dtype=float)


def assert_messages_equal_embedded(rec, data):
    n = len(data)
    stamps = [step_ns(k, 1000) for k in range(n)]
    m = rec.messages
    for topic in RECORDED_TOPICS:
        assert sorted(m[topic]) == stamps, topic
    pairs = [('road/profile', 'position', data.road), ('road/profile', 'velocity', data.road_rate),
             ('body/corners', 'position', data.corner_pos),
             ('body/corners', 'velocity', data.corner_vel),
             ('body/corners', 'effort', data.corner_acc),
             ('suspension/deflection', 'position', data.deflection),
             ('suspension/deflection', 'velocity', data.deflection_rate),
             ('tyre/load', 'position', data.tyre_deflection),
             ('tyre/load', 'effort', data.tyre_load),
             ('state', 'position', data.position), ('state', 'velocity', data.velocity),
             ('actuator/force', 'effort', data.force)]
    for topic, field, ref in pairs:
        assert _stack(m[topic], stamps, field).tobytes() == ref.tobytes(), (topic, field)
    accel = m['body/accel']
    assert np.array([accel[ns].accel.linear.z for ns in stamps]).tobytes() == \
        data.heave_acc.tobytes()
    assert np.array([accel[ns].accel.angular.y for ns in stamps]).tobytes() == \
        data.pitch_acc.tobytes()
    assert rec.duplicates == 0


@pytest.mark.parametrize('road', ['bump', 'sine', 'random'])
@pytest.mark.parametrize('controller', ['passive', 'pid', 'ipid', 'mfaflc', 'skyhook',
                                        'groundhook', 'hybrid', 'lqr', 'lqg', 'hinf', 'mpc',
                                        'policy'])
def test_lockstep_in_one_process_equals_the_embedded_graph(ros, controller, road):
    ros(run_parameters(controller, road, duration=0.3, record=True))
    plant, rec = run_in_process(None, controller)
    result = run(RunSpec.from_sources(controller, road, 0.3), Sinks(keep_data=True))
    data, stats = result.data, result.stats
    assert plant.plant.k == len(data) == 300 and not plant.failed
    assert_messages_equal_embedded(rec, data)
    c = plant.counts()
    assert c == dict(late_commands=0, rejected_commands=0, waits=c['waits'], rejected_road=0,
                     late_road=0)
    assert not plant.gate.tripped and stats.rejected_commands == 0


def test_realtime_in_one_process_stamps_road_and_plant_alike(ros):
    params = run_parameters('pid', 'sine', duration=0.5, record=True)
    params['plant_node']['mode'] = 'realtime'
    params['road_node']['mode'] = 'realtime'
    ros(params)
    plant, rec = run_in_process(None, 'pid')
    assert plant.plant.k == 500 and not plant.failed
    stamps = [step_ns(k, 1000) for k in range(500)]
    for topic in ('road/profile', 'body/corners', 'state', 'body/accel'):
        assert sorted(rec.messages[topic]) == stamps, topic
    assert rec.duplicates == 0
    assert 'steps/s wall' in plant.summary()


@pytest.mark.parametrize('topic', RECORDED_TOPICS)
def test_raw_payloads_are_the_rmw_and_the_bag_bytes(topic):
    """What the nodes publish raw: rclpy's serialisation of the message, and the bag's bytes."""
    lay = ros_wire.layout(topic)
    rng = random.Random(topic)
    for ns in (0, 999_999_999, 1_000_000_000, rng.randrange(10**13)):
        values = [rng.gauss(0.0, 100.0) for _ in range(lay.n_values)]
        data = lay.encode(ns, values)
        assert data == bag_layout.serialize(topic, ns, values)
        msg = deserialize_message(data, TYPES[topic])
        assert stamp_ns(msg.header.stamp) == ns
        assert serialize_message(msg) == data
    clock = ros_wire.layout('/clock')
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 345
    assert clock.encode(12_000_000_345, ()) == serialize_message(msg)


def test_messages_in_another_layout_take_the_full_deserialiser(ros):
    """A road with a frame id and no names (a bag from elsewhere) is taken; bad names refused."""
    ros(run_parameters('pid', 'bump'))
    plant, ctrl = PlantNode(), ControllerNode('pid')
    try:
        msg = JointState(position=[0.01, 0.02], velocity=[0.1, 0.2])
        msg.header.frame_id = 'map'
        plant.road_callback(serialize_message(msg))
        z, z_rate = plant.protocol.road_buffer.samples[0]
        assert z.tolist() == [0.01, 0.02] and z_rate.tolist() == [0.1, 0.2]
        msg.name = ['rear', 'front']
        msg.header.stamp.nanosec = 1_000_000
        plant.road_callback(serialize_message(msg))
        assert plant.protocol.road_buffer.counts['rejected_road'] == 1
        corners = JointState(position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        corners.header.frame_id = 'body'
        ctrl.corners_callback(serialize_message(corners))
        assert 0 in ctrl.pairs.corners and ctrl.rejected == 0
        bad = ros_wire.layout('suspension/deflection').encode(0, [0.0, math.nan, 0.0, 0.0])
        ctrl.deflection_callback(bad)
        assert ctrl.rejected == 1 and 0 not in ctrl.pairs.deflection
    finally:
        plant.destroy_node()
        ctrl.destroy_node()


def test_a_bad_parameter_refuses_to_start(ros):
    params = run_parameters('pid', 'bump')
    params['plant_node']['sprung_mass'] = -1.0
    ros(params)
    with pytest.raises(ParameterError) as err:
        PlantNode()
    assert str(err.value) == ('plant_node.sprung_mass = -1.0 is not allowed: expected a '
                              'finite number in [100, 3000]')


def test_gain_changes_apply_once_and_refuse_out_of_range(ros):
    ros(run_parameters('pid', 'bump'))
    node = ControllerNode('pid')
    try:
        core = node.core
        kp = node.get_parameter('kp').value
        (same,) = node.set_parameters([Parameter('kp', Parameter.Type.DOUBLE, kp)])
        assert same.successful and node.core is core, 'a gain set to itself keeps the state'
        (bad,) = node.set_parameters([Parameter('kp', Parameter.Type.DOUBLE, -5.0)])
        assert not bad.successful
        assert bad.reason == 'Parameter kp out of range Min: 0.0, Max: 10000.0, value: -5.0'
        assert node.core is core
        (good,) = node.set_parameters([Parameter('kp', Parameter.Type.INTEGER, 20)])
        assert good.successful and node.get_parameter('kp').value == 20.0
        assert node.core is not core
        (ro,) = node.set_parameters([Parameter('sample_time', Parameter.Type.DOUBLE, 0.002)])
        assert not ro.successful
    finally:
        node.destroy_node()


def test_ros2_param_set_through_the_cli(ros, tmp_path):
    ros(run_parameters('pid', 'bump'))
    node = ControllerNode('pid')
    loop = LeanLoop([node])
    env = dict(os.environ, ROS_DOMAIN_ID=str(node.context.get_domain_id()))
    try:
        def ros2(*args):
            proc = subprocess.Popen(['ros2', 'param', *args], env=env, text=True,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            spin_until(loop, lambda: proc.poll() is not None, timeout=60.0)
            return proc.stdout.read()

        full = f'{NAMESPACE}/pid_node'
        kp = node.get_parameter('kp').value
        core = node.core
        assert 'Set parameter successful' in ros2('set', full, 'kp', str(kp))
        assert node.core is core
        out = ros2('set', full, 'kp', '-5.0')
        assert 'Setting parameter failed' in out and 'Min: 0.0, Max: 10000.0' in out, out
        assert 'Set parameter successful' in ros2('set', full, 'kp', '21.0')
        assert node.get_parameter('kp').value == 21.0 and node.core is not core
    finally:
        node.destroy_node()


# ------------------------------------------------------------------ processes: ros2 run, launch

def bag_payloads(bag: Path) -> dict[str, dict[int, bytes]]:
    """Raw CDR payloads of a bag by topic and header stamp (duplicates fail)."""
    from mcap.reader import make_reader
    out: dict[str, dict[int, bytes]] = {}
    files = sorted(Path(bag).glob('*.mcap'))
    assert files, f'no mcap file in {bag}'
    for f in files:
        with open(f, 'rb') as fh:
            for _, channel, message in make_reader(fh).iter_messages():
                sec, nsec = struct.unpack_from('<iI', message.data, 4)
                topic = out.setdefault(channel.topic, {})
                key = sec * 1_000_000_000 + nsec
                assert key not in topic, f'duplicate {channel.topic} at {key} ns'
                topic[key] = bytes(message.data)
    return out


@pytest.fixture
def graph_env(tmp_path):
    """Environment of a run in its own domain, tagged to find every process it left."""
    tag = uuid.uuid4().hex
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)), HALFCAR_TEST_TAG=tag)
    yield env
    deadline = time.monotonic() + 10.0   # a node sent SIGTERM as the script ended is still leaving
    while tagged_processes(tag) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = {pid: command_line(pid) for pid in tagged_processes(tag)}
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f'processes left behind: {left}'


def command_line(pid: int) -> str:
    try:
        return (Path('/proc') / str(pid) / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return '?'


def tagged_processes(tag: str) -> list[int]:
    pids = []
    for proc in Path('/proc').iterdir():
        if proc.name.isdigit():
            try:
                if f'HALFCAR_TEST_TAG={tag}'.encode() in (proc / 'environ').read_bytes():
                    pids.append(int(proc.name))
            except OSError:
                pass
    return pids


def busy_loops(n=2):
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(n)]


def run_graph(env, out, *args, timeout=300):
    cmd = ['ros2', 'run', 'halfcar_bringup', 'run_graph.sh', *args, '--out', str(out)]
    return subprocess.run(cmd, env=env, text=True, capture_output=True, timeout=timeout)


def only_bag(out: Path) -> Path:
    bags = [p for p in out.iterdir() if p.is_dir()]
    assert len(bags) == 1, bags
    return bags[0]


@pytest.mark.parametrize('controller,road,busy', [('pid', 'bump', 2), ('lqg', 'random', 0),
                                                  ('hybrid', 'sine', 0), ('hinf', 'sine', 0),
                                                  ('mpc', 'bump', 0), ('policy', 'random', 0)])
def test_run_graph_bag_is_byte_identical_to_halfcar_run(graph_env, tmp_path, controller,
                                                         road, busy):
    if controller in ('lqr', 'lqg', 'hinf', 'mpc'):
        # their factories design with python-control (hinf: and slycot; mpc: scipy and osqp);
        # the nodes run on the interpreter colcon built them for (Jazzy's), which may lack
        # them: lend it this venv's packages, after its own
        extra = sysconfig.get_paths()['purelib']
        graph_env['PYTHONPATH'] = os.pathsep.join(
            p for p in (graph_env.get('PYTHONPATH', ''), extra) if p)
    loops = busy_loops(busy)
    try:
        proc = run_graph(graph_env, tmp_path / 'ros', '--controller', controller, '--road', road,
                         '--duration', '1')
    finally:
        for p in loops:
            p.kill()
    assert proc.returncode == 0, proc.stderr[-3000:]
    bag = only_bag(tmp_path / 'ros')
    subprocess.run([sys.executable, '-m', 'halfcar_bringup.cli.main', 'run', '--controller',
                    controller, '--road', road, '--duration', '1', '--out',
                    str(tmp_path / 'emb'), '--quiet'], check=True, capture_output=True)
    ros_bag, emb_bag = bag_payloads(bag), bag_payloads(tmp_path / 'emb' / f'{controller}_{road}')
    assert sorted(ros_bag) == sorted(emb_bag) == sorted(f'/halfcar/{t}' for t in RECORDED_TOPICS)
    stamps = [step_ns(k, 1000) for k in range(1000)]
    for topic in ros_bag:
        assert sorted(ros_bag[topic]) == stamps, topic
        assert ros_bag[topic] == emb_bag[topic], topic
    assert 'no rejected, late or missed messages' in proc.stderr
    # halfcar metrics of the ROS bag, with the script's parameter file, equals the embedded run's
    params = next((tmp_path / 'ros').glob('*.params.yaml'))
    metrics = [json.loads(subprocess.run(
        [sys.executable, '-m', 'halfcar_bringup.cli.main', 'metrics', str(b), '--json', *extra],
        check=True, capture_output=True, text=True).stdout)
        for b, extra in ((bag, ['--params', str(params)]),
                         (tmp_path / 'emb' / f'{controller}_{road}', []))]
    assert metrics[0] == metrics[1]
    if road == 'bump':
        assert 'settling_time_s' in metrics[0]


def assert_finalised_consecutive(bag: Path) -> int:
    """The bag has its metadata and every topic holds steps 0..n-1 once; returns n."""
    assert (bag / 'metadata.yaml').exists(), 'the recorder did not finalise the bag'
    payloads = bag_payloads(bag)
    counts = {}
    for topic, msgs in payloads.items():
        stamps = sorted(msgs)
        assert stamps == [step_ns(k, 1000) for k in range(len(stamps))], topic
        counts[topic] = len(stamps)
    plant = {counts[f'/halfcar/{t}'] for t in ('body/accel', 'body/corners', 'state',
                                                'suspension/deflection', 'tyre/load')}
    assert len(plant) == 1, counts
    n = plant.pop()
    assert n > 0 and counts['/halfcar/actuator/force'] in (n - 1, n), counts
    assert counts['/halfcar/road/profile'] >= n, counts
    return n


def wait_for_text(proc, path: Path, text: str, timeout=120.0):
    deadline = time.monotonic() + timeout
    while text not in path.read_text(errors='replace'):
        assert proc.poll() is None, path.read_text()[-3000:]
        assert time.monotonic() < deadline, f'no {text!r} in time'
        time.sleep(0.1)


def signal_once_stepping(cmd, env, log: Path, sig) -> None:
    """Start `cmd` (output to `log`), send `sig` a second after the plant starts stepping, and
    wait for it to end (killed after 60 s)."""
    with open(log, 'w') as fh:
        proc = subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)
        try:
            wait_for_text(proc, log, 'connected: stepping')
            time.sleep(1.0)
            os.kill(proc.pid, sig)
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_run_graph_stopped_by_a_signal_leaves_a_finalised_bag(graph_env, tmp_path, sig):
    log = tmp_path / 'log.txt'
    # The script itself (ros2 run's wrapper does not pass signals on): as `kill PID` would.
    prefix = subprocess.run(['ros2', 'pkg', 'prefix', 'halfcar_bringup'], env=graph_env,
                            check=True, capture_output=True, text=True).stdout.strip()
    signal_once_stepping([f'{prefix}/lib/halfcar_bringup/run_graph.sh', '--controller', 'pid',
                          '--road', 'sine', '--duration', '600', '--out', str(tmp_path / 'out')],
                         graph_env, log, sig)
    text = log.read_text()
    assert 'interrupted' in text, text[-2000:]
    assert assert_finalised_consecutive(only_bag(tmp_path / 'out')) > 10


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_the_launch_file_stopped_by_a_signal_leaves_a_finalised_bag(graph_env, tmp_path, sig):
    bag = tmp_path / 'launch_bag'
    signal_once_stepping(['ros2', 'launch', 'halfcar_bringup', 'halfcar.launch.py',
                          'controller:=pid', 'road:=sine', 'duration:=600', 'record:=true',
                          f'bag:={bag}'], graph_env, tmp_path / 'log.txt', sig)
    # On SIGTERM ros2 launch exits at once ("can result in orphaned processes"); the nodes
    # stop on their parent's death (PR_SET_PDEATHSIG) and the recorder after them.
    wait_gone(graph_env['HALFCAR_TEST_TAG'])
    assert assert_finalised_consecutive(bag) > 10
    text = (tmp_path / 'log.txt').read_text()
    if sig == signal.SIGINT:   # launch's shutdown event removed it
        assert_launch_params_removed(text)
        return
    # SIGTERM ends ros2 launch without that event: the next launch removes the file (its
    # launch's PID is gone) and leaves those of running launches and other names alone
    left = launch_params_file(text)
    assert left.exists()
    alive = left.with_name(f'halfcar_pid_sine_{os.getpid()}_x.params.yaml')
    other = left.with_name(f'halfcar_notes_{uuid.uuid4().hex}.params.yaml')
    for f in (alive, other):
        f.write_text('kept\n')
    try:
        sweep = subprocess.run([ros2_python(), '-c', SWEEP_STALE, str(LAUNCH_FILE)],
                               env=graph_env, capture_output=True, text=True, timeout=120)
        assert sweep.returncode == 0, sweep.stderr[-2000:]
        assert str(left) in json.loads(sweep.stdout)
        assert not left.exists() and alive.exists() and other.exists()
    finally:
        alive.unlink()
        other.unlink()


LAUNCH_FILE = Path(__file__).parents[1] / 'src/halfcar_bringup/launch/halfcar.launch.py'
SWEEP_STALE = '''
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location('halfcar_launch', sys.argv[1])
launch_file = importlib.util.module_from_spec(spec)
spec.loader.exec_module(launch_file)
print(json.dumps(launch_file.remove_stale_parameter_files()))
'''
"""`remove_stale_parameter_files` of the launch file, under launch's own interpreter."""


def ros2_python() -> str:
    """The interpreter `ros2` runs under (the one with launch and its dependencies)."""
    with open(shutil.which('ros2')) as fh:
        return fh.readline()[2:].split()[0]


def launch_params_file(text: str) -> Path:
    """The parameter file halfcar.launch.py generated, as its log names it."""
    found = re.search(r'parameters in (\S+\.params\.yaml)', text)
    assert found, text[-2000:]
    return Path(found.group(1))


def assert_launch_params_removed(text: str) -> None:
    """The parameter file halfcar.launch.py generated (named in its log) is gone."""
    path = launch_params_file(text)
    assert not path.exists(), path


def wait_gone(tag: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while tagged_processes(tag) and time.monotonic() < deadline:
        time.sleep(0.2)


def test_realtime_controller_swap_trips_the_watchdog_and_hands_over(graph_env, tmp_path):
    """Realtime (in lockstep a missing controller only pauses the plant)."""
    out = tmp_path / 'out'
    out.mkdir()
    params = tmp_path / 'rt.yaml'
    user = tmp_path / 'user.yaml'
    user.write_text('/**:\n  ros__parameters:\n    mode: realtime\n')
    subprocess.run(['ros2', 'run', 'halfcar_bringup', 'halfcar_composed', '--write-params',
                    str(params), '--controller', 'pid', '--road', 'sine', '--duration', '4',
                    '--params', str(user), '--record'], env=graph_env, check=True,
                   capture_output=True)
    args = ['--ros-args', '-r', '__ns:=/halfcar', '--params-file', str(params)]
    logs = {name: open(tmp_path / f'{name}.log', 'w') for name in ('rec', 'road', 'pid',
                                                                   'plant', 'passive')}

    def start(name, cmd):
        return subprocess.Popen(cmd, env=graph_env, stdout=logs[name], stderr=subprocess.STDOUT,
                                start_new_session=True)

    from halfcar_bringup.run.ros_params import write_recorder_qos
    qos = write_recorder_qos(tmp_path / 'qos.yaml')
    bag = out / 'swap'
    procs = [start('rec', ['ros2', 'bag', 'record', '-s', 'mcap', '-o', str(bag),
                           '--qos-profile-overrides-path', str(qos), '--topics',
                           *[f'/halfcar/{t}' for t in RECORDED_TOPICS]]),
             start('road', ['ros2', 'run', 'road_profile', 'road_node', *args]),
             start('pid', ['ros2', 'run', 'halfcar_controller', 'pid_node', *args]),
             # the next controller, up (compiled kernels loaded) but inactive: the handover
             # below does not wait for a process to start
             start('passive', ['ros2', 'run', 'halfcar_controller', 'passive_node',
                               '--ros-args', '-r', '__ns:=/halfcar', '--', '--inactive'])]
    try:
        wait_for_text(procs[3], tmp_path / 'passive.log', 'inactive (standby)')
        plant = start('plant', ['ros2', 'run', 'halfcar_plant', 'plant_node', *args])
        procs.append(plant)
        wait_for_text(plant, tmp_path / 'plant.log', 'connected: stepping')
        time.sleep(1.0)
        os.killpg(procs[2].pid, signal.SIGINT)   # the controller leaves ...
        procs[2].wait(timeout=30)
        time.sleep(0.1)                          # ... the watchdog trips (20 ms) ...
        rclpy.init(domain_id=int(graph_env['ROS_DOMAIN_ID']))
        node = rclpy.create_node('test_handover')
        try:                                     # ... and another takes over
            assert Swapper(node, '/halfcar', 30.0).transition(
                'passive_node', Transition.TRANSITION_ACTIVATE)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        plant.wait(timeout=120)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
        for fh in logs.values():
            fh.close()
    text = (tmp_path / 'plant.log').read_text()
    assert plant.returncode == 0, text[-3000:]
    assert 'WATCHDOG at t = ' in text and 'applying u = 0' in text, text[-3000:]
    assert 'control resumed' in text.split('WATCHDOG at t = ')[1], text[-3000:]
    force = sorted(bag_payloads(bag)['/halfcar/actuator/force'])
    gaps = [(a, b) for a, b in zip(force, force[1:]) if b - a > 20_000_000]
    assert gaps, 'the bag shows the controller gap'
    assert force[-1] > gaps[0][1] >= gaps[0][0], 'and the new controller after it'


def readme_ros_commands() -> str:
    """The bash block of the README's "With ROS 2 Jazzy" section, verbatim."""
    text = (ROOT / 'README.md').read_text()
    section = text.split('## With ROS 2 Jazzy', 1)[1].split('\n## ', 1)[0]
    return section.split('```bash\n', 1)[1].split('```', 1)[0]


def test_readme_ros_section(graph_env):
    """Every command of the README's ROS section, in order, in the repository root."""
    script = readme_ros_commands()
    jazzy = ROOT.parent / 'shared' / 'ros2-jazzy'
    if not (jazzy / 'activate.sh').exists():
        # a worktree not next to ../shared (CI's clone is): the same commands, its real place
        where = os.environ.get('HALFCAR_ROS2_JAZZY', '/work/shared/ros2-jazzy')
        script = script.replace('../shared/ros2-jazzy', where)
    out = ROOT / 'bags' / 'ros'
    subprocess.run(['rm', '-rf', str(out)], check=True)
    try:
        log = out.parent / 'ros_readme.log'
        with open(log, 'w') as fh:   # a file, not a pipe: a stray background job cannot hang it
            proc = subprocess.run(['bash', '-eo', 'pipefail', '-c', script], cwd=ROOT,
                                  env=graph_env, stdout=fh, stderr=subprocess.STDOUT, timeout=600)
        text = log.read_text()
        assert proc.returncode == 0, text[-4000:]
        ros_bags = sorted(p.name.rsplit('_', 1)[0] for p in out.iterdir()
                          if p.is_dir() and p.name != 'pid_bump')
        assert ros_bags == ['mfaflc_bump']
        assert assert_finalised_consecutive(out / 'pid_bump') == 1000
        # run_graph.sh's metrics and the launch bag's: settling times (a bump) for both
        assert len(re.findall(r'^settling_time_s ', text, re.M)) == 2
        assert text.count('stopped (duration reached: 1000 steps') == 5   # replay included
        # every node compiled, the replay's nodes started by plain ros2 run included
        assert 'numba is not importable' not in text, text[-4000:]
    finally:
        subprocess.run(['rm', '-rf', str(out), str(out.parent / 'ros_readme.log')], check=True)
