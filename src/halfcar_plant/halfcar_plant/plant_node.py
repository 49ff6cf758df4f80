# Copyright 2026 halfcar maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""plant_node: the half-car plant on ROS 2 topics, and the clock of the graph.

A thin adapter: the protocol is `lockstep.Lockstep` (default) or
`realtime.Realtime` (ROS-free, tested without ROS); this node turns
``road/profile`` and ``actuator/force`` messages into their calls and their
`Port` calls into ``clock`` (relative: ``/halfcar/clock``, one clock per
graph), the five output topics and ``/diagnostics``.  It runs on `LeanLoop`
(subscriptions and parameter services, no executor tasks).
Messages go out and come in as serialized CDR (`ros_wire`): the same bytes,
without rclpy's message conversion.

Stepping starts when a road source and a controller are connected (and, with
``wait_for_recorder``, a recorder on every topic) and have stayed so for
`start_gate.START_SETTLE` s: a message published before a reader matched is
lost.  The node says what is missing (`PlantNode.missing`); `StartGate`
decides when.
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import AccelStamped
import numpy as np
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from halfcar_plant import ros_wire
from halfcar_plant.diagnostics import ERROR, OK, WARN, Diagnostics, poll_diagnostics, publish_final
from halfcar_plant.lean_loop import LeanLoop, flush_publishers, settle_memory, topic_qos
from halfcar_plant.lockstep import Lockstep
from halfcar_plant.model import VehicleParams
from halfcar_plant.node_main import node_options, parse_node_args, run_node
from halfcar_plant.parameters import PLANT_NODE_PARAMETERS, PLANT_PARAMETERS
from halfcar_plant.plant import CommandGate, Plant, step_ns
from halfcar_plant.realtime import Realtime
from halfcar_plant.ros_parameters import SpecParameters
from halfcar_plant.start_gate import StartGate
from halfcar_plant.stamps import stamp_ns
from halfcar_plant.stop import StopFlag

RECORDER_PACE = 1000
"""In lockstep with a recorder, every RECORDER_PACE steps the plant waits (at most
`RECORDER_WAIT` s) until every reader acknowledged what it published: a recorder starved of
CPU then lags at most this many samples (the road 200 more), never the QUEUE_DEPTH after
which a reliable keep-last writer overwrites what the recorder has not taken (a bag with
holes).  Costs about 18 % of the lockstep rate (docs/ros2.md)."""

RECORDER_WAIT = 2.0


class PlantNode(Node):
    """The half-car plant: a `Lockstep` or `Realtime` protocol behind ROS topics."""

    REALTIME_PRIORITY = 30
    """SCHED_FIFO priority asked for in realtime (`node_main.run_node`): the clock of the
    graph, above the controller (25), whose answer is due within the tick, and the road (20),
    which runs ahead; run_graph.sh and the launch file give the same under ``chrt``."""

    def __init__(self):
        super().__init__('plant_node', **node_options())
        self.params = SpecParameters(self, PLANT_PARAMETERS, PLANT_NODE_PARAMETERS)
        v = self.params.values
        self.rate_hz = int(v['rate_hz'])
        self.plant = Plant(VehicleParams.from_parameters(
            {s.name: v[s.name] for s in PLANT_PARAMETERS}), dt=1.0 / self.rate_hz)
        self.gate = CommandGate(v['force_limit'], v['command_timeout'])
        self.lockstep = v['mode'] == 'lockstep'
        n_steps = int(round(v['duration'] * self.rate_hz))
        if self.lockstep:
            self.protocol = Lockstep(self.plant, self.gate, n_steps, self,
                                     v['lockstep_wait'], v['lockstep_timeout'])
        else:
            self.protocol = Realtime(self.plant, self.gate, n_steps, self,
                                     hold=v['realtime_hold'])
        warm_up(self.plant, self.gate)
        self.wait_for_recorder = bool(v['wait_for_recorder'])
        self.pace_recorder = self.wait_for_recorder and self.lockstep
        self.report_period = float(v['report_period'])
        qos = topic_qos()
        self.pub_clock = self.create_publisher(ClockMsg, 'clock', qos)
        self.pub_accel = self.create_publisher(AccelStamped, 'body/accel', qos)
        self.pub_corners = self.create_publisher(JointState, 'body/corners', qos)
        self.pub_deflection = self.create_publisher(JointState, 'suspension/deflection', qos)
        self.pub_tyre = self.create_publisher(JointState, 'tyre/load', qos)
        self.pub_state = self.create_publisher(JointState, 'state', qos)
        self.sub_road = self.create_subscription(JointState, 'road/profile',
                                                 self.road_callback, qos, raw=True)
        self.sub_command = self.create_subscription(JointState, 'actuator/force',
                                                    self.command_callback, qos, raw=True)
        self.wire = {t: ros_wire.layout(t) for t in (
            '/clock', 'body/accel', 'body/corners', 'suspension/deflection', 'tyre/load',
            'state', 'road/profile', 'actuator/force')}
        self.start_gate = StartGate(self.protocol, self.missing, prime=not self.lockstep)
        self.diagnostics = Diagnostics(self, self.diagnostic_status,
                                       lambda: step_ns(self.plant.k, self.rate_hz))
        self._said_stop = False
        self._reported_at = time.monotonic()
        self.get_logger().info(
            f'{v["mode"]} at {self.rate_hz} Hz, '
            + (f'{n_steps} steps ({v["duration"]:g} s)' if n_steps else 'no end')
            + '; waiting for the road and a controller')

    # -- Port: what the protocol sends ------------------------------------------------------
    def clock(self, ns: int) -> None:
        self.pub_clock.publish(self.wire['/clock'].encode(ns, ()))

    def outputs(self, ns: int, out, x) -> None:
        # The two controller inputs go first: the answer is computed while the rest go out.
        w = self.wire
        self.pub_corners.publish(w['body/corners'].encode(ns, np.concatenate(
            (out.corner_pos, out.corner_vel, out.corner_acc)).tolist()))
        self.pub_deflection.publish(w['suspension/deflection'].encode(ns, np.concatenate(
            (out.deflection, out.deflection_rate)).tolist()))
        self.pub_accel.publish(w['body/accel'].encode(
            ns, (float(out.heave_acc), float(out.pitch_acc))))
        self.pub_tyre.publish(w['tyre/load'].encode(ns, np.concatenate(
            (out.tyre_deflection, out.tyre_load)).tolist()))
        self.pub_state.publish(w['state'].encode(ns, x.tolist()))
        if self.pace_recorder and self.plant.k % RECORDER_PACE == RECORDER_PACE - 1:
            flush_publishers(self.publishers, RECORDER_WAIT)

    def log(self, level: str, text: str) -> None:
        # One call site per severity: rclpy refuses a second severity from the same line.
        if level == 'info':
            self.get_logger().info(text)
        elif level == 'warn':
            self.get_logger().warning(text)
        else:
            self.get_logger().error(text)

    # -- messages ---------------------------------------------------------------------------
    def road_callback(self, data: bytes) -> None:
        got = self.wire['road/profile'].decode(data)
        if got is None:                   # another writer's layout (e.g. a bag from elsewhere)
            msg = ros_wire.deserialize_message(data, JointState)
            self.protocol.road(stamp_ns(msg.header.stamp), msg.position, msg.velocity,
                               msg.name, time.monotonic())
        else:
            ns, v = got
            self.protocol.road(ns, v[:2], v[2:], (), time.monotonic())

    def command_callback(self, data: bytes) -> None:
        got = self.wire['actuator/force'].decode(data)
        if got is None:
            msg = ros_wire.deserialize_message(data, JointState)
            self.protocol.command(stamp_ns(msg.header.stamp), msg.effort, msg.name,
                                  time.monotonic())
        else:
            self.protocol.command(got[0], got[1], (), time.monotonic())

    # -- wall clock -------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.protocol.done

    @property
    def failed(self) -> bool:
        return self.protocol.failed

    def poll(self, now: float) -> float:
        """Wall-clock work (start gate, waits, realtime ticks, reports); seconds to sleep."""
        if now - self._reported_at >= self.report_period:
            self._reported_at = now
            self.report()
        if self.done:
            return 0.0
        if not self.start_gate.started:
            wait = self.start_gate.poll(now)
            if self.start_gate.started:
                self.get_logger().info('road and controller connected: stepping')
            return wait
        if self.lockstep:
            self.protocol.poll(now)
            return 0.1
        return max(0.0, self.protocol.poll(now) - time.monotonic())

    def missing(self) -> list[str]:
        """What the start gate still waits for, in words (empty: every reader is there)."""
        missing = []
        if self.count_publishers('road/profile') < 1:
            missing.append('a road/profile publisher (road_node, or ros2 bag play)')
        if self.count_publishers('actuator/force') < 1:
            missing.append('a controller (an actuator/force publisher)')
        if (self.pub_corners.get_subscription_count() < 1
                or self.pub_deflection.get_subscription_count() < 1):
            missing.append('the controller subscriptions to body/corners and '
                           'suspension/deflection')
        if self.wait_for_recorder and not (
                self.pub_accel.get_subscription_count() >= 1
                and self.pub_tyre.get_subscription_count() >= 1
                and self.pub_state.get_subscription_count() >= 1
                and self.pub_corners.get_subscription_count() >= 2
                and self.pub_deflection.get_subscription_count() >= 2
                and self.count_subscribers('road/profile') >= 2
                and self.count_subscribers('actuator/force') >= 2):
            missing.append('a recorder subscribed to every recorded topic')
        return missing

    def report(self) -> None:
        """Progress and counters (every report_period of wall time)."""
        if not self.start_gate.started:
            missing = self.missing()
            if missing:
                self.get_logger().info('waiting for ' + '; '.join(missing))
        elif not self.done:
            self.get_logger().info(self.summary())

    def counts(self) -> dict:
        """Every counter of the run: protocol, road buffer and command gate."""
        c = dict(self.protocol.counts)
        c.update(self.protocol.road_buffer.counts)
        c['rejected_commands'] += self.gate.rejected
        return c

    def summary(self) -> str:
        """One line: where the run is and what went wrong so far."""
        start = self.start_gate.started_at
        wall = 0.0 if start is None else time.monotonic() - start
        rate = self.plant.k / wall if wall > 0 else 0.0
        bad = ', '.join(f'{k.replace("_", " ")} {n}' for k, n in self.counts().items() if n)
        return (f't = {self.plant.t:.3f} s, {self.plant.k} steps ({rate:.0f} steps/s wall)'
                + (', WATCHDOG ON (u = 0)' if self.gate.tripped else '')
                + (f'; {bad}' if bad else '; no rejected, late or missed messages'))

    def diagnostic_status(self) -> tuple[int, str, dict]:
        """``/diagnostics``: the summary line, the counters, watchdog and (realtime) lateness."""
        counts = self.counts()
        level = (ERROR if self.failed else
                 WARN if self.gate.tripped or any(counts.values()) else OK)
        state = ('waiting for ' + '; '.join(self.missing()) if not self.start_gate.started
                 else self.protocol.reason if self.done else 'stepping')
        values = {'state': state, 't': f'{self.plant.t:.3f}', 'steps': self.plant.k,
                  'mode': 'lockstep' if self.lockstep else 'realtime',
                  'watchdog': 'TRIPPED (u = 0)' if self.gate.tripped else 'ok', **counts}
        late = None if self.lockstep else self.protocol.lateness
        if late is not None and len(late):
            values.update({'lateness_median_us': f'{late.quantile(0.5) * 1e6:.0f}',
                           'lateness_p99_us': f'{late.quantile(0.99) * 1e6:.0f}',
                           'lateness_max_us': f'{late.max * 1e6:.0f}',
                           'ticks_over_1ms': late.over(1e-3), 'ticks': len(late)})
        return level, self.summary(), values

    def stop(self, reason: str) -> None:
        """Stop stepping (at a step boundary) and say why, once."""
        if not self.done:
            self.protocol.stop(reason)
        if not self._said_stop:
            self._said_stop = True
            self.get_logger().info(f'stopped ({self.protocol.reason}): {self.summary()}')
            if not self.lockstep and self.protocol.lateness:
                self.get_logger().info(lateness_line(self.protocol.lateness))

    def flush(self, timeout: float = 2.0) -> None:
        """Wait (bounded) until subscribers acknowledged every message already published."""
        flush_publishers(self.publishers, timeout)


def warm_up(plant: Plant, gate: CommandGate) -> None:
    """Run every kernel of a step once on throwaway copies, before stepping.

    numba compiles (or loads from its disk cache) a kernel at its first call, which
    takes from tens to hundreds of milliseconds: inside step 1 that is a stall of
    the realtime schedule (missed ticks, a watchdog trip).  The node's own plant
    and gate are untouched.
    """
    spare = Plant(plant.params, dt=plant.dt)
    spare_gate = CommandGate(gate.force_limit, gate.timeout)
    spare_gate.accept([0.0, 0.0], 0.0)
    u, _ = spare_gate.command(0.0)
    spare.outputs(np.zeros(2))
    spare.step(u, np.zeros(2))


def lateness_line(lateness) -> str:
    """Tick start after its due time as median, p99 and max, and the ticks over 1 / 5 ms."""
    return (f'tick lateness: median {lateness.quantile(0.5) * 1e6:.0f} us, p99 '
            f'{lateness.quantile(0.99) * 1e6:.0f} us, max {lateness.max * 1e6:.0f} us; over 1 ms '
            f'{lateness.over(1e-3)}, over 5 ms {lateness.over(5e-3)} of {len(lateness)}')


def spin_plant(loop: LeanLoop, plant: PlantNode, stop: StopFlag) -> str:
    """Run `loop` until the plant is done, a stop was requested or the context ended."""
    settle_memory()
    while not stop() and not plant.done and rclpy.ok():
        now = time.monotonic()
        poll_diagnostics(loop.nodes, now)
        timeout = plant.poll(now)
        if plant.done:
            break
        loop.spin_once(timeout)
    if plant.done:
        return plant.protocol.reason
    return f'interrupted ({stop.signal_name})' if stop() else 'context shut down'


def serve_plant(nodes, stop: StopFlag) -> int:
    """Run `nodes` (the plant last) on one loop, clocked by the plant, until it is done or
    `stop`; flush every publisher; exit status 1 when the run failed, else 0."""
    plant = nodes[-1]
    plant.stop(spin_plant(LeanLoop(nodes), plant, stop))
    publish_final(nodes)
    plant.flush()
    for node in nodes[:-1]:
        flush_publishers(node.publishers)
    return 1 if plant.failed else 0


def main(args=None):
    """Run plant_node until its duration ends or SIGINT/SIGTERM; exit 2 on a bad parameter."""
    parse_node_args('plant_node', 'The half-car plant and the clock of the graph: publishes '
                    'clock and the plant topics, steps on road/profile + actuator/force.',
                    args, specs=(*PLANT_PARAMETERS, *PLANT_NODE_PARAMETERS))
    return run_node('plant_node', [PlantNode], serve_plant, args)


if __name__ == '__main__':
    sys.exit(main())
