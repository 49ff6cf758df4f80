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

"""road_node: publishes the road under the wheels on ``road/profile``, ahead of the plant.

The plant is the clock of the graph in both modes.  The node subscribes to
``/clock`` (reliable, like the plant's publisher) and answers t_k with every
sample up to t_k + ``ROAD_AHEAD_STEPS`` / rate_hz not yet published
(`lockstep.RoadAhead`), each stamped on the plant's grid: the plant finds the
sample of a step already waiting, one message per step and no round trip.
Runs on `LeanLoop`; ``/clock`` comes in and the samples go out as serialized
CDR (`halfcar_plant.ros_wire`).
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from halfcar_plant import ros_wire
from halfcar_plant.diagnostics import OK, WARN, Diagnostics
from halfcar_plant.lean_loop import serve, topic_qos
from halfcar_plant.lockstep import RoadAhead
from halfcar_plant.node_main import node_options, parse_node_args, run_node
from halfcar_plant.ros_parameters import SpecParameters
from halfcar_plant.stamps import stamp_ns

from road_profile.factory import make_road
from road_profile.parameters import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS


class RoadNode(Node):
    """Publish ``road/profile``: [front, rear] heights (position) and rates (velocity)."""

    REALTIME_PRIORITY = 20
    """SCHED_FIFO priority in realtime: below plant (30) and controller (25), it runs ahead."""

    def __init__(self):
        super().__init__('road_node', **node_options())
        self.params = SpecParameters(self, ROAD_PARAMETERS, ROAD_NODE_PARAMETERS,
                                     check=self._check, on_change=self._rebuild)
        v = self.params.values
        self.rate_hz = int(v['rate_hz'])
        self.n_steps = int(round(v['duration'] * self.rate_hz))
        self.ahead = RoadAhead(make_road(self._road_values(v), 1.0 / self.rate_hz), self.rate_hz,
                               n_steps=self.n_steps)
        # numba compiles or loads the road's kernels at their first call: here, not in a tick.
        make_road(self._road_values(v), 1.0 / self.rate_hz).sample(0.0)
        qos = topic_qos()
        self.pub = self.create_publisher(JointState, 'road/profile', qos)
        self.sub = self.create_subscription(ClockMsg, 'clock', self.clock_callback, qos,
                                            raw=True)
        self.wire_clock = ros_wire.layout('/clock')
        self.wire_road = ros_wire.layout('road/profile')
        self.samples = 0
        self.diagnostics = Diagnostics(self, self.diagnostic_status)
        self.get_logger().info(f'{v["profile"]} road at {v["speed"]:g} m/s, '
                               f'{self.ahead.window} samples ahead of /clock')

    @staticmethod
    def _road_values(values: dict) -> dict:
        return {s.name: values[s.name] for s in ROAD_PARAMETERS}

    def _check(self, values: dict) -> None:
        make_road(self._road_values(values), 1.0 / values['rate_hz'])

    def _rebuild(self, changed: set, values: dict) -> None:
        self.ahead = RoadAhead(make_road(self._road_values(values), 1.0 / self.rate_hz),
                               self.rate_hz, n_steps=self.n_steps)
        self.get_logger().info(f'road rebuilt ({", ".join(sorted(changed))} changed)')

    def diagnostic_status(self) -> tuple[int, str, dict]:
        """``/diagnostics``: samples published, off-grid clocks and non-finite samples."""
        bad = self.ahead.off_grid + self.ahead.bad_samples
        values = {'samples': self.samples, 'off_grid_clock': self.ahead.off_grid,
                  'bad_samples': self.ahead.bad_samples}
        return (WARN if bad else OK, f'{self.samples} samples published'
                + (f'; {self.ahead.off_grid} off-grid clocks, {self.ahead.bad_samples} '
                   'non-finite samples' if bad else ''), values)

    def clock_callback(self, data: bytes) -> None:
        """Publish the samples the plant's clock time asks for."""
        got = self.wire_clock.decode(data)
        now_ns = (stamp_ns(ros_wire.deserialize_message(data, ClockMsg).clock) if got is None
                  else got[0])
        off_grid, bad = self.ahead.off_grid, self.ahead.bad_samples
        encode, publish = self.wire_road.encode, self.pub.publish
        for ns, z, z_rate in self.ahead.clock(now_ns):
            publish(encode(ns, (*z, *z_rate)))
            self.samples += 1
        if self.ahead.off_grid and not off_grid:
            self.get_logger().warning(f'/clock {now_ns} ns is not on the '
                                      f'{self.rate_hz} Hz grid: road_node.rate_hz must equal '
                                      'plant_node.rate_hz')
        if self.ahead.bad_samples and not bad:
            self.get_logger().error('a road sample is not finite: not published')


def main(args=None):
    """Run road_node until SIGINT/SIGTERM; exit 2 on a bad parameter."""
    parse_node_args('road_node', 'The road under the wheels: answers the clock of its '
                    'namespace with road/profile samples up to 0.2 s ahead.', args,
                    specs=(*ROAD_PARAMETERS, *ROAD_NODE_PARAMETERS))
    return run_node('road_node', [RoadNode], serve, args)


if __name__ == '__main__':
    sys.exit(main())
