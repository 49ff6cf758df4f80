"""The ROS 2 node graph with real rclpy (issue 4): needs a sourced ROS 2 Jazzy.

Skipped, with the reason, where rclpy cannot be imported (no fake rclpy is
ever used: what can be checked without ROS is in test_node_layer_static.py).
Run on a Jazzy machine after ``colcon build`` and ``source install/setup.bash``::

    python3 -m pytest tests/test_ros_nodes.py -m ros -v

* the graph (road, plant, pid controller and a recorder on one executor)
  runs lockstep for 2 s of sim time and every recorded message equals the
  embedded graph's (``run_graph`` with a ``RunBuffer``) exactly;
* removing the controller node mid-run trips the plant's watchdog (u = 0)
  and a new controller node makes it recover;
* a bad parameter refuses to start with one line naming it, its value and the
  allowed range; a bad ``ros2 param set`` is refused with the reason, a good
  one rebuilds the controller;
* non-finite road samples are rejected and counted;
* realtime mode steps on its wall timer.
"""

from __future__ import annotations

import functools
import random
import time

import numpy as np
import pytest

rclpy = pytest.importorskip(
    'rclpy', reason='rclpy is not importable: these tests need a sourced ROS 2 Jazzy '
    '(the node layer is checked without ROS in test_node_layer_static.py)')

from geometry_msgs.msg import AccelStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from halfcar_bringup.run_config import RECORDED_TOPICS, run_parameters  # noqa: E402
from halfcar_bringup.run_config import write_parameters_file  # noqa: E402
from halfcar_bringup.scenarios import RunSpec, simulate  # noqa: E402
from halfcar_controller.controller_node import ControllerNode  # noqa: E402
from halfcar_plant.parameters import ParameterError  # noqa: E402
from halfcar_plant.plant_node import PlantNode, TOPIC_QOS, ns_stamp, stamp_ns  # noqa: E402
from halfcar_plant.plant import step_ns  # noqa: E402
from road_profile.road_node import RoadNode  # noqa: E402

pytestmark = pytest.mark.ros

NAMESPACE = '/halfcar_test'
TYPES = {topic: (AccelStamped if topic == 'body/accel' else JointState)
         for topic in RECORDED_TOPICS}


class Recorder(Node):
    """Keeps the first message of every (topic, stamp), like a bag read back."""

    def __init__(self):
        super().__init__('test_recorder')
        self.messages = {topic: {} for topic in RECORDED_TOPICS}
        self.subs = [self.create_subscription(TYPES[topic], topic,
                                              functools.partial(self.callback, topic),
                                              TOPIC_QOS)
                     for topic in RECORDED_TOPICS]

    def callback(self, topic, msg):
        self.messages[topic].setdefault(stamp_ns(msg.header.stamp), msg)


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


def spin_until(executor, condition, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, 'timed out'
        executor.spin_once(timeout_sec=0.05)


def _stack(msgs, stamps, field):
    return np.array([list(getattr(msgs[ns], field)) for ns in stamps], dtype=float)


def test_lockstep_graph_equals_the_embedded_graph(ros):
    params = run_parameters('pid', 'bump', duration=2.0, record=True)
    ros(params)
    nodes = [RoadNode(), ControllerNode('pid'), PlantNode(), Recorder()]
    road, ctrl, plant, rec = nodes
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        spin_until(executor, plant.finished.done, timeout=300.0)
        plant.flush()
        spin_until(executor, lambda: len(rec.messages['state']) >= 2000
                   and len(rec.messages['actuator/force']) >= 2000, timeout=30.0)
        executor.spin_once(timeout_sec=0.2)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()

    data, stats = simulate(RunSpec('pid', 'bump', 2.0))
    n = len(data)
    assert n == 2000 and plant.plant.k == n
    stamps = [step_ns(k, 1000) for k in range(n)]
    m = rec.messages
    for topic in RECORDED_TOPICS:
        assert sorted(m[topic]) == stamps, topic
    assert np.array_equal(_stack(m['road/profile'], stamps, 'position'), data.road)
    assert np.array_equal(_stack(m['road/profile'], stamps, 'velocity'), data.road_rate)
    accel = m['body/accel']
    assert np.array_equal([accel[ns].accel.linear.z for ns in stamps], data.heave_acc)
    assert np.array_equal([accel[ns].accel.angular.y for ns in stamps], data.pitch_acc)
    assert np.array_equal(_stack(m['body/corners'], stamps, 'position'), data.corner_pos)
    assert np.array_equal(_stack(m['body/corners'], stamps, 'velocity'), data.corner_vel)
    assert np.array_equal(_stack(m['body/corners'], stamps, 'effort'), data.corner_acc)
    assert np.array_equal(_stack(m['suspension/deflection'], stamps, 'position'),
                          data.deflection)
    assert np.array_equal(_stack(m['suspension/deflection'], stamps, 'velocity'),
                          data.deflection_rate)
    assert np.array_equal(_stack(m['tyre/load'], stamps, 'position'), data.tyre_deflection)
    assert np.array_equal(_stack(m['tyre/load'], stamps, 'effort'), data.tyre_load)
    assert np.array_equal(_stack(m['state'], stamps, 'position'), data.position)
    assert np.array_equal(_stack(m['state'], stamps, 'velocity'), data.velocity)
    assert np.array_equal(_stack(m['actuator/force'], stamps, 'effort'), data.force)
    assert all(list(m['body/corners'][ns].name) == ['front', 'rear'] for ns in stamps[:3])
    assert accel[stamps[0]].header.frame_id == 'body'
    c = plant.counts
    assert c['missed_commands'] == c['late_commands'] == c['rejected_road'] == 0
    assert plant.gate.rejected == 0 and not plant.gate.tripped
    assert stats.rejected_commands == 0 and not stats.watchdog_events


def test_swapping_the_controller_trips_the_watchdog_and_recovers(ros):
    params = run_parameters('pid', 'sine', duration=10.0)
    params['plant_node'].update(lockstep_wait=0.01, lockstep_retry=0.005)
    ros(params)
    road, plant, first = RoadNode(), PlantNode(), ControllerNode('pid')
    executor = SingleThreadedExecutor()
    for node in (road, plant, first):
        executor.add_node(node)
    second = None
    try:
        spin_until(executor, lambda: plant.plant.k >= 300)
        assert not plant.gate.tripped
        executor.remove_node(first)
        first.destroy_node()
        spin_until(executor, lambda: plant.gate.tripped, timeout=60.0)
        k_tripped = plant.plant.k
        spin_until(executor, lambda: plant.plant.k >= k_tripped + 5)
        assert np.array_equal(plant.plant.u, [0.0, 0.0]), 'the fail-safe applies u = 0'
        second = ControllerNode('passive')
        executor.add_node(second)
        spin_until(executor, lambda: not plant.gate.tripped, timeout=60.0)
        k_back = plant.plant.k
        spin_until(executor, lambda: plant.plant.k >= k_back + 100)
        assert not plant.gate.tripped
        assert plant.counts['missed_commands'] >= 20   # the gap was bridged by the watchdog
    finally:
        executor.shutdown()
        for node in (road, plant, second):
            if node is not None:
                node.destroy_node()


def test_a_bad_parameter_refuses_to_start(ros):
    params = run_parameters('pid', 'bump')
    params['plant_node']['sprung_mass'] = -1.0
    ros(params)
    with pytest.raises(ParameterError) as err:
        PlantNode()
    text = str(err.value)
    assert text == ('plant_node.sprung_mass = -1.0 is not allowed: expected a finite number '
                    'in [100, 3000]')
    assert '\n' not in text


def test_an_unknown_parameter_refuses_to_start(ros):
    params = run_parameters('pid', 'bump')
    params['road_node']['sped'] = 10.0
    ros(params)
    with pytest.raises(ParameterError, match=r'road_node\.sped is not a parameter'):
        RoadNode()


def test_runtime_gain_change_is_validated_and_applied(ros):
    ros(run_parameters('pid', 'bump'))
    node = ControllerNode('pid')
    try:
        desc = node.describe_parameter('kp')
        assert desc.read_only is False and desc.floating_point_range
        assert node.describe_parameter('sample_time').read_only is True
        core = node.core
        (bad,) = node.set_parameters([Parameter('kp', Parameter.Type.DOUBLE, -5.0)])
        assert not bad.successful and 'kp' in bad.reason
        assert node.core is core
        (good,) = node.set_parameters([Parameter('kp', Parameter.Type.INTEGER, 20)])
        assert good.successful, good.reason
        assert node.get_parameter('kp').value == 20.0 and node.core is not core
        (ro,) = node.set_parameters([Parameter('sample_time', Parameter.Type.DOUBLE, 0.002)])
        assert not ro.successful
    finally:
        node.destroy_node()


def test_plant_descriptors_carry_the_spec_ranges(ros):
    ros(run_parameters('passive', 'sine'))
    node = PlantNode()
    try:
        d = node.describe_parameter('sprung_mass')
        assert d.read_only and d.floating_point_range[0].from_value == 100.0
        assert d.floating_point_range[0].to_value == 3000.0
        assert 'kg' in d.description
        assert node.describe_parameter('rate_hz').integer_range[0].to_value == 20000
        assert 'lockstep' in node.describe_parameter('mode').additional_constraints
    finally:
        node.destroy_node()


def test_non_finite_road_samples_are_rejected(ros):
    ros(run_parameters('passive', 'sine'))
    plant = PlantNode()
    talker = Node('test_talker')
    pub = talker.create_publisher(JointState, 'road/profile', TOPIC_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(plant)
    executor.add_node(talker)
    try:
        spin_until(executor, lambda: pub.get_subscription_count() >= 1)
        msg = JointState(name=['front', 'rear'], position=[float('nan'), 0.0],
                         velocity=[0.0, 0.0])
        msg.header.stamp = ns_stamp(0)
        pub.publish(msg)
        spin_until(executor, lambda: plant.counts['rejected_road'] == 1, timeout=10.0)
        assert not plant.road_buffer
    finally:
        executor.shutdown()
        plant.destroy_node()
        talker.destroy_node()


def test_realtime_mode_steps_on_its_timer(ros):
    params = run_parameters('pid', 'sine', duration=0.5)
    params['plant_node']['mode'] = 'realtime'
    params['road_node'].update(mode='realtime', use_sim_time=False)
    params['pid_node']['use_sim_time'] = False
    ros(params)
    nodes = [RoadNode(), ControllerNode('pid'), PlantNode()]
    plant = nodes[-1]
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        spin_until(executor, plant.finished.done, timeout=60.0)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
    assert plant.plant.k == 500
    assert plant.counts['stale_commands'] < 500
    assert 'steps' in plant.summary()
