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

"""halfcar_swap: hand the graph from the active controller to another, by lifecycle transitions.

    ros2 run halfcar_bringup halfcar_swap --to pid [--namespace /halfcar]

The controller nodes are managed nodes (`halfcar_controller.controller_node`).
This is the two standard ``lifecycle_msgs/srv/ChangeState`` calls a ROS
developer could make with ``ros2 service call``, back to back: *deactivate*
every active controller of the namespace (each stops answering at once), then
*configure* (if needed) and *activate* the node of ``--to``, which takes the
answers already delivered to it and answers the newest sample nobody answered.
Between the two (milliseconds) the plant waits: lockstep pauses, realtime holds
the tick (``realtime_hold``), so no watchdog trips.
Exit status 0 swapped, 1 a transition refused or unanswered, 2 bad input (an
unknown controller, or no such node in the namespace).
"""

from __future__ import annotations

import argparse
import re
import sys
import time

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.utilities import remove_ros_args

DEFAULT_NAMESPACE = '/halfcar'
"""halfcar_bringup.run.ros_params.DEFAULT_NAMESPACE (not imported: that loads every kernel)."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='halfcar_swap', description=__doc__.splitlines()[0])
    p.add_argument('--to', required=True, metavar='CONTROLLER',
                   help='controller to activate, e.g. pid: its node CONTROLLER_node must be '
                   'running (e.g. started with --inactive)')
    p.add_argument('--namespace', default=DEFAULT_NAMESPACE, help='the graph\'s namespace')
    p.add_argument('--timeout', type=float, default=10.0,
                   help='longest wait [s] for a node\'s lifecycle services')
    return p


class Swapper:
    """Lifecycle clients of the controller nodes of one namespace."""

    def __init__(self, node, namespace: str, timeout: float):
        self.node = node
        self.ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self.timeout = timeout
        self._clients = {}

    def _call(self, name: str, srv_type, service: str, request):
        key = (name, service)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, f'{self.ns}/{name}/{service}')
        client = self._clients[key]
        if not client.wait_for_service(timeout_sec=self.timeout):
            return None
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=self.timeout)
        return future.result()

    def state(self, name: str) -> int | None:
        """Primary state id of node `name`, or None when it does not answer (its
        change_state service is looked up as well, so that a transition waits for nothing)."""
        got = self._call(name, GetState, 'get_state', GetState.Request())
        if got is None:
            return None
        key = (name, 'change_state')
        if key not in self._clients:
            self._clients[key] = self.node.create_client(
                ChangeState, f'{self.ns}/{name}/change_state')
        if not self._clients[key].wait_for_service(timeout_sec=self.timeout):
            return None
        return got.current_state.id

    def transition(self, name: str, transition: int) -> bool:
        got = self._call(name, ChangeState, 'change_state',
                         ChangeState.Request(transition=Transition(id=transition)))
        return got is not None and got.success

    def running_controllers(self) -> list[str]:
        """Names of the managed nodes of the namespace (in this graph: the controllers)."""
        deadline = time.monotonic() + min(self.timeout, 2.0)
        found = []
        while time.monotonic() < deadline:   # discovery takes a moment after start-up
            found = sorted({name.rsplit('/', 2)[-2] for name, _ in
                            self.node.get_service_names_and_types()
                            if name.endswith('/change_state')
                            and name.rsplit('/', 2)[0] == self.ns})
            if found:
                break
            time.sleep(0.1)
        return found


def swap(swapper: Swapper, target: str) -> tuple[int, str]:
    """Deactivate every other active controller, activate `target`; (exit status, message).

    Everything that can wait is done first (service discovery, states, configuring the
    target), so that between the deactivation and the activation there are only the two
    service round trips (7-24 ms measured: a pause in lockstep, held ticks in realtime).
    """
    state = swapper.state(target)
    if state is None:
        return 2, f'{swapper.ns}/{target} does not answer (start it, e.g. with --inactive)'
    if state == State.PRIMARY_STATE_UNCONFIGURED and not swapper.transition(
            target, Transition.TRANSITION_CONFIGURE):
        return 1, f'{swapper.ns}/{target} refused to configure'
    active = [n for n in swapper.running_controllers()
              if n != target and swapper.state(n) == State.PRIMARY_STATE_ACTIVE]
    for name in active:   # discovery of each change_state service, before the swap
        swapper.state(name)
    start = time.monotonic()
    for name in active:
        if not swapper.transition(name, Transition.TRANSITION_DEACTIVATE):
            return 1, f'{swapper.ns}/{name} refused to deactivate'
    if state != State.PRIMARY_STATE_ACTIVE and not swapper.transition(
            target, Transition.TRANSITION_ACTIVATE):
        return 1, f'{swapper.ns}/{target} refused to activate'
    took = (time.monotonic() - start) * 1e3
    was = ', '.join(f'{swapper.ns}/{n}' for n in active) or 'no active controller'
    return 0, f'{was} deactivated, {swapper.ns}/{target} active ({took:.0f} ms)'


def main(args=None) -> int:
    """Swap the controller of a running graph; the exit status."""
    argv = list(sys.argv if args is None else args)
    opts = _parser().parse_args(remove_ros_args(args=argv)[1:])
    if not opts.timeout > 0:
        print(f'halfcar_swap: --timeout {opts.timeout} must be above 0 s', file=sys.stderr)
        return 2
    if not re.fullmatch(r'[a-z][a-z0-9_]*', opts.to):
        print(f'halfcar_swap: --to {opts.to}: expected a controller name such as pid',
              file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = rclpy.create_node('halfcar_swap')
    try:
        code, text = swap(Swapper(node, opts.namespace, opts.timeout), f'{opts.to}_node')
    except (KeyboardInterrupt, ExternalShutdownException):
        code, text = 1, 'interrupted'
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'halfcar_swap: {text}', file=sys.stderr if code else sys.stdout)
    return code


if __name__ == '__main__':
    sys.exit(main())
