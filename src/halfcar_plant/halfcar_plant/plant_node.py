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

Lockstep (default) protocol, per step k (t_k = k / rate_hz, stamp ns_k):

1. publish ``/clock`` = t_k;
2. wait for ``road/profile`` stamped t_k (samples are buffered by stamp, so the
   road node or ``ros2 bag play`` of a bag's ``road/profile`` can feed it);
3. publish ``body/accel``, ``body/corners``, ``suspension/deflection``,
   ``tyre/load``, ``state`` of t_k, all with header.stamp = t_k, computed by
   `Plant.outputs` exactly as the embedded graph does;
4. wait for ``actuator/force`` stamped t_k; `CommandGate.accept`; then
   integrate t_k -> t_k+1 with ``gate.command(t_k)`` and the road sample of t_k;
5. k += 1.

Wall-clock safety nets (steady clock, never sim time): an unanswered ``/clock``
(and, when a controller exists, the pending controller inputs) is published
again every ``lockstep_retry`` s -- a message sent before discovery completed
is lost; if no command for t_k arrives within ``lockstep_wait`` s the plant
steps anyway with the gate's command, which the watchdog turns into u = 0
after ``command_timeout`` s of sim time (said once, loudly; and once when
commands return).  Stepping starts only when a road source and a controller
are connected (and, with ``wait_for_recorder``, a recorder on every topic).

Realtime: a steady 1/rate_hz timer applies the latest command and the latest
road sample; late ticks and stale commands are counted and reported.

This module also defines the message stamp conversions and the topic QoS
shared by every node of the graph (the stamp grid itself is `plant.step_ns`).
"""

from __future__ import annotations

import math
import signal
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from .model import VehicleParams
from .parameters import PLANT_NODE_PARAMETERS, PLANT_PARAMETERS, ParameterError
from .plant import NS_PER_S, CommandGate, Plant, ns_step, step_ns
from .ros_parameters import SpecParameters

TOPIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""SPEC section 2: reliable, keep-last 10, for every topic of the graph (and /clock)."""

ROAD_INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
"""The plant's road subscription: compatible with TOPIC_QOS, a deeper reader queue
so that ``ros2 bag play`` running ahead of the plant does not overwrite samples."""

START_SETTLE = 0.25
"""Wall time [s] the start conditions must hold before step 0: the graph shows a new
endpoint a little before every writer has matched it."""

PAIR = ['front', 'rear']
STATE_NAMES = ['heave', 'pitch', 'wheel_front', 'wheel_rear']


def stamp_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def ns_stamp(ns: int) -> Time:
    """Integer nanoseconds as a ``builtin_interfaces/Time``."""
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def finite_pair(values) -> bool:
    """True when `values` (a message array) holds exactly two finite numbers."""
    return len(values) == 2 and math.isfinite(values[0]) and math.isfinite(values[1])


def pair_names_ok(msg) -> bool:
    """JointState names are either omitted or exactly [front, rear]."""
    return len(msg.name) == 0 or list(msg.name) == PAIR


class PlantNode(Node):
    """The half-car plant: integrates `Plant` and publishes its outputs and /clock."""

    STARTING, WAIT_ROAD, WAIT_COMMAND, RUNNING, DONE = range(5)

    def __init__(self):
        super().__init__('plant_node')
        self.params = SpecParameters(self, PLANT_PARAMETERS, PLANT_NODE_PARAMETERS)
        v = self.params.values
        plant_values = {s.name: v[s.name] for s in PLANT_PARAMETERS}
        self.rate_hz = int(v['rate_hz'])
        self.dt = 1.0 / self.rate_hz
        self.plant = Plant(VehicleParams.from_parameters(plant_values), dt=self.dt)
        self.gate = CommandGate(v['force_limit'], v['command_timeout'])
        self.lockstep = v['mode'] == 'lockstep'
        self.n_steps = int(round(v['duration'] * self.rate_hz))
        self.wait = float(v['lockstep_wait'])
        self.retry = float(v['lockstep_retry'])
        self.wait_for_recorder = bool(v['wait_for_recorder'])
        self.failed = False
        """True when the run ended in error (a non-finite state): the process exits 1."""
        self.finished = Future()
        """Done (with the reason) when the plant has stopped stepping for good."""

        self.pub_clock = self.create_publisher(ClockMsg, '/clock', TOPIC_QOS)
        self.pub_accel = self.create_publisher(AccelStamped, 'body/accel', TOPIC_QOS)
        self.pub_corners = self.create_publisher(JointState, 'body/corners', TOPIC_QOS)
        self.pub_deflection = self.create_publisher(
            JointState, 'suspension/deflection', TOPIC_QOS)
        self.pub_tyre = self.create_publisher(JointState, 'tyre/load', TOPIC_QOS)
        self.pub_state = self.create_publisher(JointState, 'state', TOPIC_QOS)
        self.sub_road = self.create_subscription(
            JointState, 'road/profile', self.road_callback, ROAD_INPUT_QOS)
        self.sub_command = self.create_subscription(
            JointState, 'actuator/force', self.command_callback, TOPIC_QOS)

        # One message object per topic, refilled every step (publish serialises at once).
        self.msg_clock = ClockMsg()
        self.msg_accel = AccelStamped()
        self.msg_accel.header.frame_id = 'body'
        self.msg_corners = JointState(name=list(PAIR))
        self.msg_deflection = JointState(name=list(PAIR))
        self.msg_tyre = JointState(name=list(PAIR))
        self.msg_state = JointState(name=list(STATE_NAMES))

        self.phase = self.STARTING
        self.ns = 0                       # stamp of the current step
        self.t = 0.0                      # its time, plant.t
        self.z = None                     # road sample (z, z_rate) of the current step
        self.last_z = None                # the previous step's, for a lost sample
        self.road_buffer: dict[int, tuple] = {}
        self.latest_road = None           # realtime: newest valid road sample
        self.command_k = -1               # step index answered by the gate's command
        self.since = 0.0                  # wall time the current wait began
        self.retried_at = 0.0
        self.last_tick = None
        self.wall_start = None
        self.counts = dict(rejected_road=0, rejected_commands=0, late_commands=0,
                           missed_commands=0, lost_road_samples=0, clock_retries=0,
                           output_retries=0, late_ticks=0, stale_commands=0)
        self._said_waiting_road = False
        self._checked_at = -1.0
        self._ready_since = None

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = self.dt if not self.lockstep else min(self.retry, self.wait) / 2.0
        self.timer = self.create_timer(period, self.timer_callback, clock=steady)
        self.report_timer = self.create_timer(
            float(v['report_period']), self.report_callback, clock=steady)
        self.get_logger().info(
            f'{v["mode"]} at {self.rate_hz} Hz, '
            + (f'{self.n_steps} steps ({v["duration"]:g} s)' if self.n_steps else 'no end')
            + '; waiting for the road and a controller')

    # -- messages -------------------------------------------------------------------------
    def _fill_outputs(self, ns: int) -> None:
        out = self.plant.outputs(self.z[0])
        x = self.plant.x
        stamp = ns_stamp(ns)
        m = self.msg_accel
        m.header.stamp = stamp
        m.accel.linear.z = float(out.heave_acc)
        m.accel.angular.y = float(out.pitch_acc)
        m = self.msg_corners
        m.header.stamp = stamp
        m.position = out.corner_pos.tolist()
        m.velocity = out.corner_vel.tolist()
        m.effort = out.corner_acc.tolist()
        m = self.msg_deflection
        m.header.stamp = stamp
        m.position = out.deflection.tolist()
        m.velocity = out.deflection_rate.tolist()
        m = self.msg_tyre
        m.header.stamp = stamp
        m.position = out.tyre_deflection.tolist()
        m.effort = out.tyre_load.tolist()
        m = self.msg_state
        m.header.stamp = stamp
        m.position = x[:4].tolist()
        m.velocity = x[4:].tolist()

    def _publish_outputs(self) -> None:
        # The two controller inputs go first: the answer can be computed while the rest go out.
        self.pub_corners.publish(self.msg_corners)
        self.pub_deflection.publish(self.msg_deflection)
        self.pub_accel.publish(self.msg_accel)
        self.pub_tyre.publish(self.msg_tyre)
        self.pub_state.publish(self.msg_state)

    def _publish_clock(self) -> None:
        self.msg_clock.clock = ns_stamp(self.ns)
        self.pub_clock.publish(self.msg_clock)

    # -- callbacks -------------------------------------------------------------------------
    def road_callback(self, msg: JointState) -> None:
        """Buffer a road sample by stamp (lockstep) or keep the newest (realtime)."""
        if not (finite_pair(msg.position) and finite_pair(msg.velocity) and pair_names_ok(msg)):
            self.counts['rejected_road'] += 1
            return
        sample = (np.array(msg.position, dtype=float), np.array(msg.velocity, dtype=float))
        if not self.lockstep:
            self.latest_road = sample
            return
        ns = stamp_ns(msg.header.stamp)
        if self.phase == self.WAIT_ROAD and ns == self.ns:
            self._road_ready(sample)
        elif self.phase == self.STARTING or ns > self.ns:
            if len(self.road_buffer) < 1_000_000:
                self.road_buffer[ns] = sample

    def command_callback(self, msg: JointState) -> None:
        """Take the controller's answer; in lockstep, the one for the pending sample steps."""
        ns = stamp_ns(msg.header.stamp)
        if self.lockstep:
            if self.phase != self.WAIT_COMMAND or ns != self.ns:
                if ns < self.ns:
                    self.counts['late_commands'] += 1
                return
            if pair_names_ok(msg):
                self.gate.accept(msg.effort, self.t)   # counts non-finite in gate.rejected
            else:
                self.counts['rejected_commands'] += 1
            self._finish_step()
            return
        k = ns_step(ns, self.rate_hz)
        if k <= self.command_k or k > self.plant.k:
            self.counts['late_commands'] += 1
            return
        if not pair_names_ok(msg):
            self.counts['rejected_commands'] += 1
        elif self.gate.accept(msg.effort, k * self.dt):
            self.command_k = k

    def timer_callback(self) -> None:
        """Steady-clock tick: start gate, lockstep retries and grace, or a realtime step."""
        now = time.monotonic()
        if self.phase == self.DONE:
            return
        if self.phase == self.STARTING:
            if now - self._checked_at < 0.01:
                return
            self._checked_at = now
            if not (self._peers_ready() and (self.lockstep or self.latest_road is not None)):
                self._ready_since = None
            elif self._ready_since is None:
                self._ready_since = now
            elif now - self._ready_since >= START_SETTLE:
                self.wall_start = now
                self.get_logger().info('road and controller connected: stepping')
                if self.lockstep:
                    self._begin_step()
                else:
                    self.z = self.latest_road
                    self._start_realtime(now)
            return
        if not self.lockstep:
            self._realtime_step(now)
            return
        if self.phase == self.WAIT_ROAD:
            if now - self.retried_at >= self.retry:
                self.retried_at = now
                self.counts['clock_retries'] += 1
                self._publish_clock()
            if now - self.since >= self.wait:
                later = [ns for ns in self.road_buffer if ns > self.ns]
                if later:
                    # The sample of t_k is lost for good: hold the last one (ZOH).
                    self.counts['lost_road_samples'] += 1
                    sample = self.last_z or self.road_buffer[min(later)]
                    for ns in [ns for ns in self.road_buffer if ns <= self.ns]:
                        del self.road_buffer[ns]
                    self._road_ready(sample)
                elif not self._said_waiting_road:
                    self._said_waiting_road = True
                    self.get_logger().warning(
                        f'no road/profile sample for t = {self.t:.3f} s yet: is road_node '
                        '(or ros2 bag play of road/profile) running?')
        elif self.phase == self.WAIT_COMMAND:
            if now - self.since >= self.wait:
                self.counts['missed_commands'] += 1
                self._finish_step()
            elif (now - self.retried_at >= self.retry
                    and self.count_publishers('actuator/force') > 0):
                self.retried_at = now
                self.counts['output_retries'] += 1
                self.pub_corners.publish(self.msg_corners)
                self.pub_deflection.publish(self.msg_deflection)

    def report_callback(self) -> None:
        """Progress and counters, every report_period of wall time."""
        if self.phase == self.STARTING:
            missing = self._missing()
            if missing:
                self.get_logger().info('waiting for ' + '; '.join(missing))
            return
        if self.phase != self.DONE:
            self.get_logger().info(self.summary())

    # -- lockstep --------------------------------------------------------------------------
    def _begin_step(self) -> None:
        self.ns = step_ns(self.plant.k, self.rate_hz)
        self.t = self.plant.t
        self.phase = self.WAIT_ROAD
        self.since = self.retried_at = time.monotonic()
        self._publish_clock()
        sample = self.road_buffer.pop(self.ns, None)
        if sample is not None:
            self._road_ready(sample)

    def _road_ready(self, sample) -> None:
        self.z = sample
        self._said_waiting_road = False
        self._fill_outputs(self.ns)
        self.phase = self.WAIT_COMMAND
        self.since = self.retried_at = time.monotonic()
        self._publish_outputs()

    def _finish_step(self) -> None:
        u, changed = self.gate.command(self.t)
        if changed:
            self._say_watchdog()
        self._integrate(u)
        if self.phase != self.DONE:
            self._begin_step()

    def _integrate(self, u) -> None:
        self.plant.step(u, self.z[0])
        self.last_z = self.z
        if not np.all(np.isfinite(self.plant.x)):
            self.get_logger().error(f'the plant state is not finite after t = {self.t:.6f} s')
            self.failed = True
            self.stop('plant state not finite')
        elif self.n_steps and self.plant.k >= self.n_steps:
            self.stop(f'duration reached: {self.plant.k} steps, t = {self.plant.t:g} s')

    def _say_watchdog(self) -> None:
        if self.gate.tripped:
            age = self.t - self.gate.stamp
            self.get_logger().warning(
                f'WATCHDOG at t = {self.t:.3f} s: no valid actuator/force for '
                + ('ever' if math.isinf(age) else f'{age * 1e3:.0f} ms')
                + f' (> command_timeout {self.gate.timeout * 1e3:g} ms of sim time): '
                'applying u = 0, the passive car, until commands return')
        else:
            self.get_logger().info(f'actuator/force is back at t = {self.t:.3f} s: control '
                                   'resumed')

    # -- realtime --------------------------------------------------------------------------
    def _start_realtime(self, now: float) -> None:
        self.phase = self.RUNNING
        self.ns = step_ns(self.plant.k, self.rate_hz)
        self.t = self.plant.t
        self.last_tick = now
        self._fill_outputs(self.ns)
        self._publish_outputs()

    def _realtime_step(self, now: float) -> None:
        if now - self.last_tick > 1.5 * self.dt:
            self.counts['late_ticks'] += 1
        self.last_tick = now
        if self.command_k != self.plant.k:
            self.counts['stale_commands'] += 1
        u, changed = self.gate.command(self.t)
        if changed:
            self._say_watchdog()
        self._integrate(u)
        if self.phase == self.DONE:
            return
        self.z = self.latest_road
        self.ns = step_ns(self.plant.k, self.rate_hz)
        self.t = self.plant.t
        self._fill_outputs(self.ns)
        self._publish_outputs()

    # -- start, stop -----------------------------------------------------------------------
    def _missing(self) -> list[str]:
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

    def _peers_ready(self) -> bool:
        return not self._missing()

    def summary(self) -> str:
        """One line: where the run is and what went wrong so far."""
        c = dict(self.counts)
        c['rejected_commands'] += self.gate.rejected
        wall = 0.0 if self.wall_start is None else time.monotonic() - self.wall_start
        rate = self.plant.k / wall if wall > 0 else 0.0
        bad = ', '.join(f'{k.replace("_", " ")} {n}' for k, n in c.items() if n)
        return (f't = {self.plant.t:.3f} s, {self.plant.k} steps ({rate:.0f} steps/s wall)'
                + (', WATCHDOG ON (u = 0)' if self.gate.tripped else '')
                + (f'; {bad}' if bad else '; no rejected, late or missed messages'))

    def stop(self, reason: str) -> None:
        """Stop stepping for good (at a step boundary) and complete `finished`."""
        if self.phase == self.DONE:
            return
        self.phase = self.DONE
        self.timer.cancel()
        self.get_logger().info(f'stopped ({reason}): {self.summary()}')
        if not self.finished.done():
            self.finished.set_result(reason)

    def flush(self, timeout: float = 2.0) -> None:
        """Wait (bounded) until subscribers acknowledged every message already published."""
        deadline = time.monotonic() + timeout
        for pub in (self.pub_corners, self.pub_deflection, self.pub_accel, self.pub_tyre,
                    self.pub_state, self.pub_clock):
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - context already shut down: nothing to flush
                break


class StopRequest:
    """SIGINT/SIGTERM as a flag checked between callbacks, never mid-step.

    rclpy's own handlers shut the context down wherever Python happens to be,
    which could leave a step half published; the plant processes therefore
    init rclpy with ``SignalHandlerOptions.NO`` and install this instead.
    """

    def __init__(self):
        self.requested = False
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, signum, frame):
        self.requested = True


def spin_until_stopped(executor, plant: PlantNode, stop: StopRequest) -> str:
    """Spin `executor` until the plant finished, a stop was requested or the context ended."""
    try:
        while rclpy.ok() and not stop.requested and not plant.finished.done():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 'interrupted'
    if plant.finished.done():
        return plant.finished.result()
    return 'interrupted (SIGINT)' if stop.requested else 'context shut down'


def main(args=None):
    """Run plant_node until its duration ends or SIGINT; exit 2 on a bad parameter."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    try:
        node = PlantNode()
    except ParameterError as exc:
        get_logger('plant_node').fatal(str(exc))
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        reason = spin_until_stopped(executor, node, stop)
        node.stop(reason)
        node.flush()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node.failed else 0


if __name__ == '__main__':
    sys.exit(main())
