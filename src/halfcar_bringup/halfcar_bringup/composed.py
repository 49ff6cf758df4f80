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

"""halfcar_composed: road, plant and controller nodes on one executor in one process.

rclpy has no component container (ros2/rclpy issue #575), so this follows
ros2/examples ``rclpy/executors/examples_rclpy_executors/composed.py``: the
node classes are imported, added to one executor and spun.  Topics still go
through the middleware, but without process switches; the lockstep results
are the same as with three processes.

Usage (parameters from one file with fully qualified node names)::

    ros2 run halfcar_bringup halfcar_composed --controller pid \\
        --ros-args -r __ns:=/halfcar --params-file run.params.yaml

The same executable writes that file, from a road preset, a duration and an
optional user parameter file (this is what run_graph.sh and the launch file
use, so the three ways of running share one set of parameters)::

    ros2 run halfcar_bringup halfcar_composed --write-params run.params.yaml \\
        --controller pid --road bump [--duration S] [--params YAML] [--record]
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from halfcar_controller import registry
from halfcar_controller.controller_node import ControllerNode
from halfcar_plant.parameters import ParameterError
from halfcar_plant.plant_node import PlantNode, spin_until_stopped, StopRequest
from road_profile.road_node import RoadNode

from .run_config import DEFAULT_NAMESPACE, run_parameters, write_parameters_file
from .scenarios import PRESETS

def make_executor(kind: str = 'single'):
    """A ``SingleThreadedExecutor``, or the ``EventsExecutor`` where rclpy has it (>= 7.1.4)."""
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            get_logger('halfcar_composed').warning(
                'rclpy.experimental.EventsExecutor needs rclpy >= 7.1.4: using '
                'SingleThreadedExecutor')
        else:
            return EventsExecutor()
    return SingleThreadedExecutor()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='halfcar_composed', description=__doc__.splitlines()[0])
    p.add_argument('--controller', required=True, choices=sorted(registry.CONTROLLERS))
    p.add_argument('--executor', choices=('single', 'events'), default='single',
                   help='SingleThreadedExecutor (default) or rclpy.experimental.EventsExecutor')
    p.add_argument('--write-params', metavar='FILE',
                   help='write the parameter file of a run to FILE and exit')
    p.add_argument('--road', choices=sorted(PRESETS), default='sine')
    p.add_argument('--duration', type=float, help='simulated time [s] (default: the preset)')
    p.add_argument('--params', metavar='YAML', help='ROS 2 parameter file with overrides')
    p.add_argument('--namespace', default=DEFAULT_NAMESPACE)
    p.add_argument('--record', action='store_true',
                   help='the plant waits for a recorder before step 0')
    return p


def main(args=None):
    """Write a run's parameter file, or run the three nodes on one executor."""
    argv = sys.argv if args is None else args
    opts = _parser().parse_args(remove_ros_args(args=argv)[1:])
    if opts.write_params:
        try:
            params = run_parameters(opts.controller, opts.road, opts.duration, opts.params,
                                    opts.record)
        except (ParameterError, ValueError) as exc:
            print(f'halfcar_composed: {exc}', file=sys.stderr)
            return 2
        print(write_parameters_file(opts.write_params, params, opts.namespace))
        return 0

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    nodes = []
    try:
        nodes.append(RoadNode())
        nodes.append(ControllerNode(opts.controller))
        nodes.append(PlantNode())
    except (ParameterError, ValueError) as exc:
        get_logger('halfcar_composed').fatal(str(exc))
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    plant = nodes[-1]
    executor = make_executor(opts.executor)
    for node in nodes:
        executor.add_node(node)
    try:
        reason = spin_until_stopped(executor, plant, stop)
        plant.stop(reason)
        plant.flush()
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if plant.failed else 0


if __name__ == '__main__':
    sys.exit(main())
