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

"""halfcar_composed: road, plant and controller nodes on one loop in one process.

rclpy has no component container (ros2/rclpy issue #575), so this follows
ros2/examples ``rclpy/executors/examples_rclpy_executors/composed.py``: the
node classes are imported and run together, here on one `LeanLoop`.  Topics
still go through the middleware, without process switches; the lockstep
results are the same as with three processes.

Usage::

    ros2 run halfcar_bringup halfcar_composed --controller pid --road bump [--duration S] \\
        [--params YAML] [--record] [--namespace NS]
    ros2 run halfcar_bringup halfcar_composed --controller pid \\
        --ros-args -r __ns:=/halfcar --params-file run.params.yaml

The first form builds the run's parameters (the road preset, the duration,
then ``--params``) and runs with them in NS (default /halfcar); ``--ros-args``
given as well override them.  With ``--write-params FILE`` the same
parameters are written to FILE instead (what run_graph.sh and the launch file
use, so the three ways of running share one set of parameters).
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile

from rclpy.utilities import remove_ros_args

from halfcar_controller import registry
from halfcar_controller.controller_node import ControllerNode
from halfcar_plant.node_main import run_node
from halfcar_plant.parameters import ParameterError
from halfcar_plant.plant_node import PlantNode, serve_plant
from road_profile.road_node import RoadNode

from halfcar_bringup.run.ros_params import DEFAULT_NAMESPACE, run_parameters, write_parameters_file
from halfcar_bringup.run.spec import PRESETS

RUN_OPTIONS = ('road', 'duration', 'params', 'record', 'namespace')
"""Options that make the process build its own run parameters."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='halfcar_composed', description=__doc__.splitlines()[0])
    p.add_argument('--controller', required=True, choices=sorted(registry.CONTROLLERS))
    p.add_argument('--write-params', metavar='FILE',
                   help='write the parameter file of a run to FILE and exit')
    p.add_argument('--road', choices=sorted(PRESETS), help='road preset (default sine)')
    p.add_argument('--duration', type=float, help='simulated time [s] (default: the preset)')
    p.add_argument('--params', metavar='YAML', help='ROS 2 parameter file with overrides')
    p.add_argument('--namespace', help=f'node namespace (default {DEFAULT_NAMESPACE})')
    p.add_argument('--record', action='store_true', default=None,
                   help='the plant waits for a recorder before step 0')
    p.add_argument('--standby', action='append', default=[], metavar='CONTROLLER',
                   choices=sorted(registry.CONTROLLERS),
                   help='with --write-params: also the section of a standby controller '
                   '(repeatable; started with --inactive, swapped in by halfcar_swap)')
    return p


def _run_parameters(opts) -> dict:
    return run_parameters(opts.controller, opts.road or 'sine', opts.duration, opts.params,
                          bool(opts.record), standby=opts.standby)


def main(args=None):
    """Write a run's parameter file, or run the three nodes on one loop."""
    argv = list(sys.argv if args is None else args)
    opts = _parser().parse_args(remove_ros_args(args=argv)[1:])
    namespace = opts.namespace or DEFAULT_NAMESPACE
    if opts.standby and not opts.write_params:
        print('halfcar_composed: --standby only with --write-params (the composed process runs '
              'one controller; start standbys with run_graph.sh --standby or launch standby:=)',
              file=sys.stderr)
        return 2
    own = opts.write_params or any(getattr(opts, o) is not None for o in RUN_OPTIONS)
    if own:
        try:
            params = _run_parameters(opts)
        except (ParameterError, ValueError) as exc:
            print(f'halfcar_composed: {exc}', file=sys.stderr)
            return 2
    if opts.write_params:
        print(write_parameters_file(opts.write_params, params, namespace))
        return 0
    with tempfile.TemporaryDirectory(prefix='halfcar_composed_') as tmp:
        if own:
            path = write_parameters_file(f'{tmp}/run.params.yaml', params, namespace)
            argv = [argv[0], '--ros-args', '-r', f'__ns:={namespace}', '--params-file',
                    str(path), '--', *argv[1:]]
        return _run(argv, opts.controller)


def _run(argv: list, controller: str) -> int:
    return run_node('halfcar_composed',
                    [RoadNode, functools.partial(ControllerNode, controller), PlantNode],
                    serve_plant, argv)


if __name__ == '__main__':
    sys.exit(main())
