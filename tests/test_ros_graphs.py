"""The graph as ROS developers run it (issue 22): managed controller swaps, graphs side by side.

Needs what tests/test_ros_nodes.py needs (a sourced Jazzy and this workspace), and skips
or fails the same way.  Every check is on stamps, bytes and counts, never on timing:

* a lockstep run with mfaflc active and pid on standby, swapped mfaflc -> pid -> mfaflc
  by lifecycle transitions (``halfcar_swap``, then the same calls from this process),
  under run_graph.sh and under the launch file: every stamp of every topic once, no
  watchdog; before the first swap every message equals ``halfcar run``'s; each
  controller's forces after a swap are its core, started from zero, on the bag's
  inputs; ``/diagnostics`` of every node in the bag, the answers of the two
  controllers summing to the steps and every node compiled;
* two graphs in two namespaces of one domain at once (run_graph.sh ``--namespace`` and the
  launch file's ``namespace:=``): both bags byte-identical to ``halfcar run``, with its
  field table in their custom data (``ros2 bag record --custom-data``);
* every node executable answers ``--help`` without starting, on a Python with numba; a
  parameter file whose keys address another namespace is named in one warning line.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip(
    'rclpy', reason='rclpy is not importable: these tests need a sourced ROS 2 Jazzy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from test_ros_nodes import (assert_launch_params_removed, graph_env, only_bag,  # noqa: E402, F401
                            wait_for_text)

from halfcar_bags.reader import read_metadata  # noqa: E402
from halfcar_bringup.run.ros_params import RECORDED_TOPICS  # noqa: E402
from halfcar_bringup.run.spec import RunSpec  # noqa: E402
from halfcar_bringup.swap import Swapper, swap  # noqa: E402
from halfcar_plant import ros_wire  # noqa: E402
from halfcar_plant.field_table import FIELDS_KEY, fields_json  # noqa: E402
from halfcar_plant.plant import step_ns  # noqa: E402
from halfcar_plant.rundata import Measurement  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
DURATION = 30   # s of sim time: two swaps fit in it however fast the machine steps


def read_bag(bag: Path):
    """(payloads by topic and stamp, every /diagnostics status as (name, values dict))."""
    from mcap.reader import make_reader
    payloads, statuses = {}, []
    for f in sorted(Path(bag).glob('*.mcap')):
        with open(f, 'rb') as fh:
            for _, channel, message in make_reader(fh).iter_messages():
                if channel.topic == '/diagnostics':
                    for st in deserialize_message(message.data, DiagnosticArray).status:
                        statuses.append((st.name, {kv.key: kv.value for kv in st.values}))
                    continue
                topic = payloads.setdefault(channel.topic, {})
                sec = int.from_bytes(message.data[4:8], 'little', signed=True)
                nsec = int.from_bytes(message.data[8:12], 'little')
                key = sec * 1_000_000_000 + nsec
                assert key not in topic, f'duplicate {channel.topic} at {key} ns'
                topic[key] = bytes(message.data)
    return payloads, statuses


def assert_every_stamp_once(payloads, n: int, namespace: str = '/halfcar') -> None:
    """Every recorded topic of `namespace` holds the stamps of steps 0..n-1 (`read_bag` has
    already refused a stamp twice)."""
    stamps = [step_ns(k, 1000) for k in range(n)]
    for topic in RECORDED_TOPICS:
        assert sorted(payloads[f'{namespace}/{topic}']) == stamps, f'{topic}: missing or extra'


def docs_blocks(after: str = '') -> list[str]:
    """The bash blocks of docs/ros2.md (those after the text `after`), in order."""
    text = (ROOT / 'docs' / 'ros2.md').read_text()
    if after:
        text = text.split(after, 1)[1]
    return [b.split('```', 1)[0] for b in text.split('```bash\n')[1:]]


@contextlib.contextmanager
def ran_as_it_stands(script: str, env, name: str, outputs):
    """Run a docs block in the repository root (``bash -eo pipefail``, its output in
    bags/NAME_recipe.log), assert that it exited 0 and yield its output; `outputs` (what the
    block writes) and the log are removed before and after."""
    log = ROOT / 'bags' / f'{name}_recipe.log'
    paths = [*outputs, log]

    def clean():
        for path in paths:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
    clean()
    try:
        with open(log, 'w') as fh:
            proc = subprocess.run(['bash', '-eo', 'pipefail', '-c', script], cwd=ROOT,
                                  env=env, stdout=fh, stderr=subprocess.STDOUT, timeout=600)
        got = log.read_text()
        assert proc.returncode == 0, got[-3000:]
        yield got
    finally:
        clean()


def embedded_payloads(tmp_path, controller, road, duration):
    out = tmp_path / f'emb_{controller}'
    subprocess.run([sys.executable, '-m', 'halfcar_bringup.cli.main', 'run', '--controller',
                    controller, '--road', road, '--duration', str(duration), '--out', str(out),
                    '--quiet'], check=True, capture_output=True, timeout=300)
    return read_bag(out / f'{controller}_{road}')[0]


def relative(payloads, namespace):
    return {t[len(namespace) + 1:]: msgs for t, msgs in payloads.items()}


def replay(controller, k0, inputs, forces, dt=1e-3):
    """Steps from `k0` on where `controller`'s core, fresh at `k0`, gives the bag's force."""
    spec = RunSpec.from_sources(controller, 'sine', DURATION)
    core = spec.entry.factory(spec.controller_values)
    corners, deflection = inputs
    k = k0
    while k < len(forces):
        c, d = corners[k], deflection[k]
        meas = Measurement(np.array(c[0:2]), np.array(c[2:4]), np.array(c[4:6]),
                           np.array(d[0:2]), np.array(d[2:4]))
        u = np.asarray(core.update(k * dt, meas, dt), dtype=float).tolist()
        if u != list(forces[k]):
            break
        k += 1
    return k


def check_swapped(bag: Path, tmp_path) -> list:
    """The bag of a mfaflc -> pid -> mfaflc run: complete, equal to halfcar run before the
    first swap, each side of a swap its controller's core; the /diagnostics statuses."""
    n = DURATION * 1000
    payloads, statuses = read_bag(bag)
    assert_every_stamp_once(payloads, n)
    got = relative(payloads, '/halfcar')
    stamps = [step_ns(k, 1000) for k in range(n)]
    emb = relative(embedded_payloads(tmp_path, 'mfaflc', 'sine', DURATION), '/halfcar')
    assert got['road/profile'] == emb['road/profile']

    def values(topic):
        lay = ros_wire.layout(topic)
        return [lay.decode(got[topic][ns])[1] for ns in stamps]

    forces = values('actuator/force')
    inputs = (values('body/corners'), values('suspension/deflection'))
    k1 = next(k for k in range(n) if got['actuator/force'][stamps[k]]
              != emb['actuator/force'][stamps[k]])
    assert k1 > 0
    for topic in RECORDED_TOPICS:   # before the swap: halfcar run's, byte for byte
        last = k1 if topic == 'actuator/force' else k1 + 1
        assert all(got[topic][ns] == emb[topic][ns] for ns in stamps[:last]), topic
    k2 = replay('pid', k1, inputs, forces)
    assert k1 < k2 < n, (k1, k2)
    assert replay('mfaflc', k2, inputs, forces) == n, 'mfaflc again, from zero, to the end'
    return statuses


def final_statuses(statuses) -> dict:
    last = {}
    for name, values in statuses:
        last[name] = values
    return last


def check_diagnostics(statuses, text: str) -> None:
    last = final_statuses(statuses)
    nodes = {f'/halfcar/{n}' for n in ('plant_node', 'road_node', 'mfaflc_node', 'pid_node')}
    assert nodes <= set(last), sorted(last)
    plant = last['/halfcar/plant_node']
    n = DURATION * 1000
    assert plant['steps'] == str(n) and plant['watchdog'] == 'ok', plant
    for key in ('late_commands', 'rejected_commands', 'rejected_road', 'late_road'):
        assert plant[key] == '0', (key, plant)
    # the end-of-run report says the same
    assert f't = {DURATION:.3f} s, {n} steps' in text
    assert 'no rejected, late or missed messages' in text.split('stopped (')[-1]
    answers = [int(last[f'/halfcar/{c}_node']['answers']) for c in ('mfaflc', 'pid')]
    assert sum(answers) == n and min(answers) > 0, answers
    assert last['/halfcar/mfaflc_node']['state'] == 'active'
    for name in nodes:
        assert last[name]['compiled'].startswith('compiled'), (name, last[name]['compiled'])
    per_node = {}
    for name, _ in statuses:
        per_node[name] = per_node.get(name, 0) + 1
    assert min(per_node[name] for name in nodes) >= 2, 'live statuses, not only the last'


def stop(proc) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.parametrize('how', ['run_graph', 'launch'])
def test_lockstep_swap_by_lifecycle_transitions(graph_env, tmp_path, how):  # noqa: F811
    out = tmp_path / 'out'
    if how == 'run_graph':
        cmd = ['ros2', 'run', 'halfcar_bringup', 'run_graph.sh', '--controller', 'mfaflc',
               '--standby', 'pid', '--road', 'sine', '--duration', str(DURATION),
               '--diagnostics', '--out', str(out)]
    else:
        cmd = ['ros2', 'launch', 'halfcar_bringup', 'halfcar.launch.py', 'controller:=mfaflc',
               'standby:=pid', 'road:=sine', f'duration:={DURATION}', 'record:=true',
               'diagnostics:=true', f'bag:={out / "bag"}']
    log = tmp_path / 'log.txt'
    with open(log, 'w') as fh:
        proc = subprocess.Popen(cmd, env=graph_env, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        wait_for_text(proc, log, 'connected: stepping', timeout=180)
        time.sleep(1.0)
        cli = subprocess.run(['ros2', 'run', 'halfcar_bringup', 'halfcar_swap', '--to', 'pid'],
                             env=graph_env, capture_output=True, text=True, timeout=60)
        assert cli.returncode == 0, cli.stderr
        assert '/halfcar/mfaflc_node deactivated, /halfcar/pid_node active' in cli.stdout
        time.sleep(1.0)
        rclpy.init(domain_id=int(graph_env['ROS_DOMAIN_ID']))
        node = rclpy.create_node('test_swap')
        try:
            code, text = swap(Swapper(node, '/halfcar', 10.0), 'mfaflc_node')
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        assert code == 0, text
        proc.wait(timeout=600)
    finally:
        stop(proc)
    text = log.read_text()
    assert proc.returncode == 0, text[-3000:]
    assert 'WATCHDOG' not in text and 'exited early' not in text, text[-3000:]
    statuses = check_swapped(out / 'bag' if how == 'launch' else only_bag(out), tmp_path)
    check_diagnostics(statuses, text)
    if how == 'launch':
        assert_launch_params_removed(text)


RT_DURATION = 12   # s of wall time: two in-process swaps fit in it


def stepped_with_its_answer(got, spec, k: int) -> bool:
    """True when the bag's state at step k+1 is the plant's step from its state at k with the
    force stamped k and the road of k (the tick waited for that answer: no stale command)."""
    _, plant, _ = spec.build()
    stamp, nxt = step_ns(k, 1000), step_ns(k + 1, 1000)
    plant.x = np.array(ros_wire.layout('state').decode(got['state'][stamp])[1])
    plant.step(ros_wire.layout('actuator/force').decode(got['actuator/force'][stamp])[1],
               ros_wire.layout('road/profile').decode(got['road/profile'][stamp])[1][0:2])
    return plant.x.tolist() == list(ros_wire.layout('state').decode(got['state'][nxt])[1])


RT_ATTEMPTS = 3
"""Realtime swap runs at most: a run whose plant was already in its watchdog state when a swap
began (the host starved the 2 cores: seen once in CI, 946 late ticks in the first 982, the
watchdog tripping every few tens of ms with no swap near; a tripped plant does not hold its
ticks), or had already fallen a whole hold behind its schedule before the first swap (seen in a
slow hour of this VM: every tick ~100 ms late from the start; a tick that late is stepped at
once, held or not), cannot show what the test claims, and is run again."""


def _kept_real_time(statuses, before: float, hold: float) -> bool:
    """True when the plant's last `/diagnostics` status before sim time `before` reports no
    tick later than `hold` [s] so far: until then every tick could wait for its answer."""
    seen = [v for name, v in statuses if name.endswith('/plant_node')
            and 'lateness_max_us' in v and float(v['t']) < before]
    return bool(seen) and float(seen[-1]['lateness_max_us']) < hold * 1e6


def _tripped_at(text: str, t: float) -> bool:
    """True when the plant's watchdog was tripped at sim time `t` (its last WATCHDOG line
    before `t` not yet followed by "actuator/force is back")."""
    events = sorted([(float(w), True) for w in re.findall(r'WATCHDOG at t = ([0-9.]+) s', text)]
                    + [(float(w), False) for w in
                       re.findall(r'actuator/force is back at t = ([0-9.]+) s', text)])
    before = [tripped for when, tripped in events if when <= t]
    return bool(before) and before[-1]


def _realtime_swap_run(env: dict, where: Path):
    """One mfaflc -> pid -> mfaflc realtime run (`test_realtime_swap_...`): its log text,
    exit status, bag directory and the swap times (old controller's last answer, new one's
    first)."""
    where.mkdir()
    params = where / 'realtime.yaml'
    params.write_text('/**:\n  ros__parameters:\n    mode: realtime\n')
    out = where / 'out'
    log = where / 'log.txt'
    with open(log, 'w') as fh:
        proc = subprocess.Popen(
            ['ros2', 'run', 'halfcar_bringup', 'run_graph.sh', '--controller', 'mfaflc',
             '--standby', 'pid', '--road', 'sine', '--duration', str(RT_DURATION),
             '--params', str(params), '--diagnostics', '--out', str(out)],
            env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_for_text(proc, log, 'connected: stepping', timeout=180)
        rclpy.init(domain_id=int(env['ROS_DOMAIN_ID']))
        node = rclpy.create_node('test_rt_swap')
        try:
            swapper = Swapper(node, '/halfcar', 10.0)
            for target in ('pid_node', 'mfaflc_node'):
                time.sleep(2.0)
                code, text = swap(swapper, target)
                assert code == 0, text
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        proc.wait(timeout=300)
    finally:
        stop(proc)
    text = log.read_text()
    last = [float(t) for t in re.findall(r'_node\]: inactive after t = ([0-9.]+) s', text)]
    first = [float(t) for t in re.findall(r'_node\]: active at t = ([0-9.]+) s', text)]
    return text, proc.returncode, out, last, first


def test_realtime_swap_leaves_no_gap_for_the_watchdog(graph_env, tmp_path):  # noqa: F811
    """mfaflc -> pid -> mfaflc in a realtime graph (run_graph.sh, mode: realtime): each
    activation answers the sample after the last one the old controller answered, every
    stamp is answered once, and every tick around each swap stepped with its own answer
    (the plant held for it: no stale command, so no watchdog).  Only a run that kept real
    time before its first swap is judged (`RT_ATTEMPTS`)."""
    spec = RunSpec.from_sources('mfaflc', 'sine', RT_DURATION)
    hold = float(spec.nodes['plant_node']['realtime_hold'])
    for attempt in range(RT_ATTEMPTS):
        text, status, out, last, first = _realtime_swap_run(graph_env, tmp_path / str(attempt))
        assert status == 0, text[-3000:]
        assert len(last) == 2, text[-3000:]
        if (not any(_tripped_at(text, a) for a in last)
                and _kept_real_time(read_bag(only_bag(out))[1], last[0], hold)):
            break
    else:
        pytest.fail(f'in {RT_ATTEMPTS} runs the plant was in its watchdog state when a swap '
                    f'began or a hold behind its schedule before the first (the host did not '
                    f'keep real time): nothing to judge\n{text[-3000:]}')
    assert len(first) == 2, text[-3000:]
    for a, b in zip(last, first):
        assert round((b - a) * 1000) == 1, (a, b)   # the next sample, none left unanswered
    n = RT_DURATION * 1000
    payloads, statuses = read_bag(only_bag(out))
    assert_every_stamp_once(payloads, n)
    got = relative(payloads, '/halfcar')
    for a in last:
        k = round(a * 1000)
        held = [j for j in range(k - 5, k + 20) if not stepped_with_its_answer(got, spec, j)]
        assert not held, f'ticks around the swap at {a} s stepped on a stale command: {held}'
    watchdog = [float(t) for t in re.findall(r'WATCHDOG at t = ([0-9.]+) s', text)]
    assert not [w for w in watchdog for a in last if a <= w <= a + 0.1], (watchdog, last)
    answers = {name: int(v['answers']) for name, v in final_statuses(statuses).items()
               if name.endswith(('/mfaflc_node', '/pid_node'))}
    assert sum(answers.values()) == n and min(answers.values()) > 0, answers


def test_two_graphs_in_two_namespaces_of_one_domain(graph_env, tmp_path):  # noqa: F811
    """run_graph.sh --namespace /car1 and the launch file's namespace:=/car2 at once, each with
    its clock in its namespace: both bags are halfcar run's, byte for byte, and carry its field
    table."""
    cmds = {'car1': ['ros2', 'run', 'halfcar_bringup', 'run_graph.sh', '--controller', 'pid',
                     '--road', 'bump', '--duration', '1', '--namespace', '/car1', '--out',
                     str(tmp_path / 'car1')],
            'car2': ['ros2', 'launch', 'halfcar_bringup', 'halfcar.launch.py', 'controller:=pid',
                     'road:=bump', 'duration:=1', 'namespace:=/car2', 'record:=true',
                     f'bag:={tmp_path / "car2" / "bag"}']}
    procs, logs = [], []
    for car, cmd in cmds.items():
        logs.append(open(tmp_path / f'{car}.log', 'w'))
        procs.append(subprocess.Popen(cmd, env=graph_env, stdout=logs[-1],
                                      stderr=subprocess.STDOUT, start_new_session=True))
    try:
        for proc in procs:
            proc.wait(timeout=300)
    finally:
        for proc, fh in zip(procs, logs):
            stop(proc)
            fh.close()
    emb = relative(embedded_payloads(tmp_path, 'pid', 'bump', 1), '/halfcar')
    assert sorted(emb) == sorted(RECORDED_TOPICS)
    for car, proc in zip(cmds, procs):
        text = (tmp_path / f'{car}.log').read_text()
        assert proc.returncode == 0, text[-3000:]
        assert 'no rejected, late or missed messages' in text, text[-3000:]
        got = relative(read_bag(only_bag(tmp_path / car))[0], f'/{car}')
        assert got == emb, f'{car}: not byte-identical to halfcar run'
        # ros2 bag record --custom-data: the field table, as halfcar run's bags carry it
        assert read_metadata(only_bag(tmp_path / car)).get(FIELDS_KEY) == fields_json(), car


@pytest.mark.parametrize('exe', [('halfcar_plant', 'plant_node'), ('road_profile', 'road_node'),
                                 ('halfcar_controller', 'pid_node')])
def test_every_node_executable_answers_help_without_starting(graph_env, exe):  # noqa: F811
    out = subprocess.run(['ros2', 'run', *exe, '--help'], env=graph_env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f'usage: {exe[1]}') and '--ros-args' in out.stdout
    assert 'parameters (ros2 param describe shows the same):' in out.stdout
    assert 'numba is not importable' not in out.stderr, 'it moved to a Python with numba'
    assert '[INFO]' not in out.stdout + out.stderr, 'no node was started'


def test_only_the_ros_part_of_the_command_line_names_parameter_files():
    from halfcar_plant.node_main import params_files
    argv = ['x', '--params-file', 'no', '--ros-args', '-r', '__ns:=/a', '--params-file', 'f.yaml',
            '--', '--params-file', 'no']
    assert params_files(argv) == ['f.yaml']


def test_a_parameter_file_for_another_namespace_is_named(graph_env, tmp_path):  # noqa: F811
    """Keys /halfcar/... for a node in /car2: one warning line naming the file and the node."""
    params = tmp_path / 'p.yaml'
    params.write_text('/halfcar/pid_node:\n  ros__parameters:\n    kp: 20.0\n')
    log = tmp_path / 'log.txt'
    with open(log, 'w') as fh:
        proc = subprocess.Popen(['ros2', 'run', 'halfcar_controller', 'pid_node', '--ros-args',
                                 '-r', '__ns:=/car2', '--params-file', str(params)],
                                env=graph_env, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        wait_for_text(proc, log, 'its values are not applied')
    finally:
        stop(proc)
    assert (f'parameter file {params}: none of its keys (/halfcar/pid_node) matches '
            '/car2/pid_node: its values are not applied') in log.read_text()


def test_docs_realtime_recipe(graph_env):  # noqa: F811
    """docs/ros2.md's realtime block, as it stands, in the repository root: a realtime run of
    run_graph.sh, every node realtime and compiled in /diagnostics, every stamp once."""
    script = next(b for b in docs_blocks() if 'mode: realtime' in b)
    out = ROOT / 'bags' / 'realtime'
    with ran_as_it_stands(script, graph_env, 'realtime', [out]) as got:
        assert 'stopped (duration reached: 10000 steps' in got, got[-3000:]
        payloads, statuses = read_bag(only_bag(out))
        assert_every_stamp_once(payloads, 10000)
        last = final_statuses(statuses)
        assert last['/halfcar/plant_node']['mode'] == 'realtime', last['/halfcar/plant_node']
        assert {'/halfcar/pid_node', '/halfcar/road_node'} <= set(last)
        assert all(v['compiled'].startswith('compiled') for v in last.values()), last


def test_docs_by_hand_swap_recipe(graph_env):  # noqa: F811
    """docs/ros2.md's by-hand block, as it stands, in the repository root: a launch graph, a
    standby started by ``ros2 run``, the swap as two ``ros2 service call``s; both succeed, the bag
    is complete, no watchdog, and every node (the by-hand one too) reports itself compiled."""
    script = docs_blocks('## Swapping the controller')[1]
    assert 'ros2 service call /halfcar/pid_node/change_state' in script
    out = ROOT / 'bags' / 'by_hand'
    with ran_as_it_stands(script, graph_env, 'by_hand',
                          [out, ROOT / 'bags' / 'by_hand.yaml']) as got:
        assert got.count('ChangeState_Response(success=True)') == 2, got[-3000:]
        assert 'WATCHDOG' not in got and 'stopped (duration reached: 5000 steps' in got
        payloads, statuses = read_bag(out)
        assert_every_stamp_once(payloads, 5000)
        last = final_statuses(statuses)
        assert {'/halfcar/pid_node', '/halfcar/mfaflc_node', '/halfcar/plant_node'} <= set(last)
        assert sum(int(last[f'/halfcar/{c}_node']['answers']) for c in ('mfaflc', 'pid')) == 5000
        assert all(v['compiled'].startswith('compiled') for v in last.values()), last


def test_docs_swap_recipe(graph_env):  # noqa: F811
    """docs/ros2.md's swap block, as it stands, in the repository root: two swaps, the bag
    complete, no watchdog, every node compiled."""
    script = docs_blocks('## Swapping the controller')[0]
    out = ROOT / 'bags' / 'swap'
    with ran_as_it_stands(script, graph_env, 'swap', [out]) as got:
        assert got.count('halfcar_swap: /halfcar/') == 2 and 'WATCHDOG' not in got, got[-3000:]
        assert 'stopped (duration reached: 20000 steps' in got
        payloads, statuses = read_bag(only_bag(out))
        assert_every_stamp_once(payloads, 20000)
        last = final_statuses(statuses)
        assert sum(int(last[f'/halfcar/{c}_node']['answers']) for c in ('mfaflc', 'pid')) == 20000
        assert all(v['compiled'].startswith('compiled') for v in last.values()), last
