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

"""road_node: publishes the road under the wheels on ``road/profile``.

Lockstep (``mode: lockstep``, default): the node subscribes to ``/clock``
itself (reliable, keep-last 10, like the plant's publisher) and answers every
clock time t_k with the road sample at t_k, stamped t_k.  A sim-time timer is
not used on purpose: rclpy's time source takes ``/clock`` best-effort with
depth 1 and a timer fires on period boundaries of a clock that jumps, so it
can skip or merge steps; a reliable subscription sees every step exactly once
(and a repeated ``/clock`` -- the plant's discovery retry -- is answered with
the same message again).

Realtime: a steady-clock timer at ``rate_hz`` publishes t_k = k / rate_hz.
"""

from __future__ import annotations

import math
import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from halfcar_plant.parameters import ParameterError
from halfcar_plant.plant import ns_step, step_ns
from halfcar_plant.plant_node import PAIR, TOPIC_QOS, ns_stamp, stamp_ns
from halfcar_plant.ros_parameters import SpecParameters

from .profiles import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS, make_road



class RoadNode(Node):
    """Publish ``road/profile``: [front, rear] heights (position) and rates (velocity)."""

    def __init__(self):
        super().__init__('road_node')
        self.params = SpecParameters(self, ROAD_PARAMETERS, ROAD_NODE_PARAMETERS,
                                     check=self._check, on_change=self._rebuild)
        v = self.params.values
        self.rate_hz = int(v['rate_hz'])
        self.dt = 1.0 / self.rate_hz
        self.road = make_road(self._road_values(v), self.dt)
        self.pub = self.create_publisher(JointState, 'road/profile', TOPIC_QOS)
        self.last_ns = None
        self.last_msg = None
        self.off_grid = 0
        self.bad_samples = 0
        if v['mode'] == 'lockstep':
            self.sub = self.create_subscription(ClockMsg, '/clock', self.clock_callback,
                                                TOPIC_QOS)
        else:
            self.k = 0
            self.timer = self.create_timer(self.dt, self.timer_callback,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'{v["profile"]} road at {v["speed"]:g} m/s, {v["mode"]}')

    @staticmethod
    def _road_values(values: dict) -> dict:
        return {s.name: values[s.name] for s in ROAD_PARAMETERS}

    def _check(self, values: dict) -> None:
        make_road(self._road_values(values), 1.0 / values['rate_hz'])

    def _rebuild(self, changed: set, values: dict) -> None:
        self.road = make_road(self._road_values(values), self.dt)
        self.last_ns = self.last_msg = None
        self.get_logger().info(f'road rebuilt ({", ".join(sorted(changed))} changed)')

    def _sample_message(self, ns: int, t: float):
        z, z_rate = self.road.sample(t)
        if not all(math.isfinite(v) for v in (z[0], z[1], z_rate[0], z_rate[1])):
            self.bad_samples += 1
            if self.bad_samples == 1:
                self.get_logger().error(f'road sample at t = {t:.6f} s is not finite: '
                                        'not published')
            return None
        msg = JointState(name=list(PAIR))
        msg.header.stamp = ns_stamp(ns)
        msg.position = [float(z[0]), float(z[1])]
        msg.velocity = [float(z_rate[0]), float(z_rate[1])]
        return msg

    def clock_callback(self, msg: ClockMsg) -> None:
        """Answer the plant's clock time with the road sample at that time."""
        ns = stamp_ns(msg.clock)
        if ns == self.last_ns:
            self.pub.publish(self.last_msg)   # the plant asked again: same answer
            return
        k = ns_step(ns, self.rate_hz)
        if step_ns(k, self.rate_hz) == ns:
            t = k * self.dt                   # bit for bit the plant's k * dt
        else:
            t = ns * 1e-9
            self.off_grid += 1
            if self.off_grid == 1:
                self.get_logger().warning(
                    f'/clock {ns} ns is not on the {self.rate_hz} Hz grid: road_node.rate_hz '
                    'must equal plant_node.rate_hz')
        out = self._sample_message(ns, t)
        if out is not None:
            self.pub.publish(out)
            self.last_ns, self.last_msg = ns, out

    def timer_callback(self) -> None:
        """Realtime: publish the next sample on the rate_hz grid."""
        out = self._sample_message(step_ns(self.k, self.rate_hz), self.k * self.dt)
        self.k += 1
        if out is not None:
            self.pub.publish(out)


def main(args=None):
    """Run road_node until Ctrl-C; exit 2 on a bad parameter."""
    rclpy.init(args=args)
    try:
        node = RoadNode()
    except ParameterError as exc:
        get_logger('road_node').fatal(str(exc))
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
