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

"""ControllerNode: one node class that runs any controller of the registry.

``passive_node``, ``pid_node``, ``ipid_node``, ``mfaflc_node`` and ``policy_node``
are this class with another registry name, so they share topics and behaviour and any
one can replace another while road and plant keep running:

* subscribes ``body/corners`` and ``suspension/deflection``, pairs them by
  exact header.stamp (`pairing.InputPairing`, ROS-free), builds a
  `Measurement` ([front, rear] float64 arrays);
* ``u = core.update(t, meas, sample_time)`` with t = k * sample_time on the
  plant's grid, bit for bit the embedded graph's t;
* publishes ``actuator/force`` (effort = u, already saturated by the core),
  header.stamp = the stamp it answers, once per stamp (a repeated sample is
  counted in `InputPairing.repeated`, never answered twice);
* rejects and counts a non-finite or malformed input, and never publishes a
  non-finite force.

Parameters come from the registry entry's spec table; ``sample_time`` is
read-only.  ``ros2 param set`` of a gain is validated by its spec and by the
controller factory; a new value is applied between two samples by building a
fresh core (its state starts again from zero); a value set to itself changes
nothing.  Runs on `LeanLoop`; messages come in and go out as serialized CDR
(`halfcar_plant.ros_wire`): the same bytes, without rclpy's message conversion.

A managed (lifecycle) node, so that a controller swap is two standard service
calls (``<node>/change_state``: deactivate one, activate another) with no step
left unanswered:

* the executable configures and activates itself at start-up; with
  ``--inactive`` it stops at *inactive*: a standby that pairs its inputs and
  watches ``actuator/force`` for the last stamp another controller answered;
* ``activate`` takes the ``actuator/force`` messages already delivered, starts
  the core from zero and answers the newest sample no controller answered yet
  (the plant may be waiting for it), then every later one; ``deactivate`` stops
  answering at once (its last answers were published before its response, so a
  standby activated after it has them).
"""

from __future__ import annotations

import functools
import math
import sys

import numpy as np
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from halfcar_plant import ros_wire
from halfcar_plant.diagnostics import OK, WARN, Diagnostics
from halfcar_plant.lean_loop import serve, topic_qos, wait_matched
from halfcar_plant.node_main import node_options, parse_node_args, run_node
from halfcar_plant.plant import ns_step, step_ns
from halfcar_plant.ros_parameters import SpecParameters
from halfcar_plant.rundata import Measurement
from halfcar_plant.stamps import finite_pair, pair_names_ok, stamp_ns

from halfcar_controller import registry
from halfcar_controller.base import CONTROLLER_NODE_PARAMETERS
from halfcar_controller.pairing import InputPairing, Standby

MATCH_WAIT = 0.2
"""Longest wait [s] of a standby's activation for its new publisher to be matched: past the
realtime plant's hold (0.1 s) a later answer is stale anyway."""


class ControllerNode(LifecycleNode):
    """Serve the controller `controller` of the registry on the graph's topics.

    Parameters
    ----------
    controller : str
        Registry name: any controller of the registry (``passive``, ``pid``, ``mfaflc``, ...).
    active : bool
        Configure and activate at once (True), or stop at *inactive*: a standby.
    """

    REALTIME_PRIORITY = 25
    """SCHED_FIFO priority in a realtime graph (the plant's mode in the node's parameter
    files): below the plant (30), above the road (20)."""

    def __init__(self, controller: str = 'passive', active: bool = True):
        self.entry = registry.get(controller)
        super().__init__(self.entry.node_name, **node_options())
        self.core_names = tuple(s.name for s in self.entry.parameters)
        self.params = SpecParameters(self, self.entry.parameters,
                                     CONTROLLER_NODE_PARAMETERS,
                                     check=self._check, on_change=self._apply)
        self.dt = float(self.params.values['sample_time'])
        self.core = self.entry.create(self._core_values(self.params.values))
        self._pending_core = None
        self._warm_up()
        self.rate_hz = int(round(1.0 / self.dt))
        qos = topic_qos()
        self.qos = qos
        self.pub = None   # made at the first activation: the plant starts on a publisher
        self.sub_corners = self.create_subscription(
            JointState, 'body/corners', self.corners_callback, qos, raw=True)
        self.sub_deflection = self.create_subscription(
            JointState, 'suspension/deflection', self.deflection_callback, qos, raw=True)
        self.wire_corners = ros_wire.layout('body/corners')
        self.wire_deflection = ros_wire.layout('suspension/deflection')
        self.wire_force = ros_wire.layout('actuator/force')
        self.pairs = InputPairing()
        self.rejected = 0
        self.bad_outputs = 0
        self.active = False
        self.standby = Standby()
        self.sub_force = None
        self.answers = 0
        self.diagnostics = Diagnostics(self, self.diagnostic_status)
        self.get_logger().info(f'{controller} controller, sample time {self.dt:g} s')
        self.trigger_configure()
        if active:
            self.trigger_activate()
        else:
            self.get_logger().info('inactive (standby): activate through '
                                   f'{self.get_fully_qualified_name()}/change_state')

    # -- lifecycle ------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Watch actuator/force: while inactive, the node learns what was answered."""
        self._watch_forces(True)
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start the core from zero; answer the newest sample no controller has answered."""
        if self.pub is None:   # a standby is no actuator/force publisher the plant could count
            self.pub = self.create_lifecycle_publisher(JointState, 'actuator/force', self.qos)
            # its first answer must not race the middleware's matching (`wait_matched`)
            wait_matched(self, self.pub, MATCH_WAIT)
        ret = super().on_activate(state)
        self._drain_forces()   # answers already delivered count, whatever the executor's order
        self._watch_forces(False)
        self.core.reset()
        self.active = True
        pending = self.standby.take_over()
        if pending is not None:
            self._answer(*pending)
        at = 'before step 0' if pending is None else f'at t = {pending[0] * 1e-9:.3f} s'
        self.get_logger().info(f'active {at}: answering body/corners')
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering, at once: the answers already published travel ahead of this
        transition's response (no wait for their acknowledgement, which takes a heartbeat
        round of the middleware: 0.2-0.4 s, a watchdog trip in realtime)."""
        self.active = False
        self._watch_forces(True)
        if self.pairs.last_ns is not None:
            self.standby.answered(self.pairs.last_ns)
        self.get_logger().info(f'inactive after {self._last_answer()}: standby')
        return super().on_deactivate(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return super().on_shutdown(state)

    def diagnostic_status(self) -> tuple[int, str, dict]:
        """``/diagnostics``: lifecycle state, answers, rejected and repeated inputs."""
        bad = self.rejected + self.bad_outputs
        values = {'controller': self.entry.name, 'state': 'active' if self.active else 'inactive',
                  'answers': self.answers, 'last_answer': self._last_answer(),
                  'rejected_inputs': self.rejected, 'repeated_inputs': self.pairs.repeated,
                  'bad_outputs': self.bad_outputs}
        return (WARN if bad else OK,
                f'{values["state"]}, {self.answers} answers, last {values["last_answer"]}'
                + (f'; {self.rejected} rejected inputs, {self.bad_outputs} bad outputs'
                   if bad else ''), values)

    def _last_answer(self) -> str:
        last = self.pairs.last_ns
        return 'no answer' if last is None else f't = {last * 1e-9:.3f} s'

    def _watch_forces(self, on: bool) -> None:
        if on and self.sub_force is None:
            self.sub_force = self.create_subscription(
                JointState, 'actuator/force', self.force_callback, self.qos, raw=True)
        elif not on and self.sub_force is not None:
            self.destroy_subscription(self.sub_force)
            self.sub_force = None

    def _drain_forces(self) -> None:
        """Take every ``actuator/force`` message already delivered to the standby."""
        if self.sub_force is None:
            return
        take = self.sub_force.handle.take_message
        while (got := take(JointState, True)) is not None:
            self.force_callback(got[0])

    def force_callback(self, data: bytes) -> None:
        """While inactive: the newest stamp another controller answered."""
        got = self.wire_force.decode(data)
        self.standby.answered(stamp_ns(ros_wire.deserialize_message(
            data, JointState).header.stamp) if got is None else got[0])

    # -- parameters -----------------------------------------------------------------------
    def _core_values(self, values: dict) -> dict:
        return {name: values[name] for name in self.core_names}

    def _check(self, values: dict) -> None:
        # The factory may refuse a combination the specs allow one by one.
        self._pending_core = self.entry.create(self._core_values(values))

    def _apply(self, changed: set, values: dict) -> None:
        # Runs in the loop between two samples: the next update uses the new core.
        self.core = self._pending_core or self.entry.create(self._core_values(values))
        self._pending_core = None
        self.get_logger().info(f'{", ".join(sorted(changed))} changed: controller rebuilt, '
                               'its state starts from zero')

    def _warm_up(self) -> None:
        """One update of a throwaway core: numba compiles or loads each kernel at its first
        call (tens to hundreds of ms), which must not happen inside the first answer."""
        zero = np.zeros(2)
        self.entry.create(self._core_values(self.params.values)).update(
            0.0, Measurement(zero, zero, zero, zero, zero), self.dt)

    # -- inputs ---------------------------------------------------------------------------
    def corners_callback(self, data: bytes) -> None:
        """Buffer a body/corners sample and answer when its deflection sample is there."""
        got = self.wire_corners.decode(data)
        if got is None:                   # another writer's layout: the full deserialiser
            msg = ros_wire.deserialize_message(data, JointState)
            if not (finite_pair(msg.position) and finite_pair(msg.velocity)
                    and finite_pair(msg.effort) and pair_names_ok(msg.name)):
                self.rejected += 1
                return
            self._take(self.pairs.put_corners, stamp_ns(msg.header.stamp),
                       (msg.position, msg.velocity, msg.effort))
            return
        ns, v = got
        if not all(map(math.isfinite, v)):
            self.rejected += 1
            return
        self._take(self.pairs.put_corners, ns, (v[0:2], v[2:4], v[4:6]))

    def deflection_callback(self, data: bytes) -> None:
        """Buffer a suspension/deflection sample and answer when its corners sample is there."""
        got = self.wire_deflection.decode(data)
        if got is None:
            msg = ros_wire.deserialize_message(data, JointState)
            if not (finite_pair(msg.position) and finite_pair(msg.velocity)
                    and pair_names_ok(msg.name)):
                self.rejected += 1
                return
            self._take(self.pairs.put_deflection, stamp_ns(msg.header.stamp),
                       (msg.position, msg.velocity, ()))
            return
        ns, v = got
        if not all(map(math.isfinite, v)):
            self.rejected += 1
            return
        self._take(self.pairs.put_deflection, ns, (v[0:2], v[2:4], ()))

    def _take(self, put, ns: int, sample: tuple) -> None:
        if self.pairs.older(ns):
            # Time went backwards: the plant was restarted.  Start from scratch.
            self.get_logger().warning(f'sample at {ns * 1e-9:.3f} s is older than the last '
                                      f'one ({self.pairs.last_ns * 1e-9:.3f} s): plant '
                                      'restarted? controller reset')
            self.core.reset()
            self.pairs.reset()
            self.standby.reset()
        pair = put(ns, sample)
        if pair is None:
            return
        if self.active:
            self._answer(ns, *pair)
        else:
            self.standby.sample(ns, *pair)

    def _answer(self, ns: int, c: tuple, d: tuple) -> None:
        meas = Measurement(np.array(c[0], dtype=float), np.array(c[1], dtype=float),
                           np.array(c[2], dtype=float), np.array(d[0], dtype=float),
                           np.array(d[1], dtype=float))
        k = ns_step(ns, self.rate_hz)
        t = k * self.dt if step_ns(k, self.rate_hz) == ns else ns * 1e-9
        u = np.asarray(self.core.update(t, meas, self.dt), dtype=float)
        if u.shape != (2,) or not (math.isfinite(u[0]) and math.isfinite(u[1])):
            self.bad_outputs += 1
            if self.bad_outputs == 1:
                self.get_logger().error(f'controller output {u!r} at t = {t:.6f} s is not two '
                                        'finite numbers: not published (the plant waits '
                                        'in lockstep, fails safe in realtime)')
            return
        self.pub.publish(self.wire_force.encode(ns, u.tolist()))
        self.answers += 1


def main(args=None, controller: str = 'passive'):
    """Run the controller node `controller` until SIGINT/SIGTERM; exit 2 on a bad parameter.

    ``--inactive`` starts it as a standby (lifecycle state *inactive*); ``--help`` says so.
    """
    entry = registry.get(controller)
    name = entry.node_name
    opts = parse_node_args(
        name, f'The {controller} controller as a managed (lifecycle) node: answers '
        'body/corners + suspension/deflection with actuator/force.', args,
        [('--inactive', 'start as a standby (lifecycle state inactive): activate it through '
          f'<namespace>/{name}/change_state to take over from the active controller')],
        (*entry.parameters, *CONTROLLER_NODE_PARAMETERS))
    return run_node(name, [functools.partial(ControllerNode, controller,
                                             active=not opts.inactive)], serve, args)


if __name__ == '__main__':
    sys.exit(main())
