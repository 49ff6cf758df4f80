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
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
import yaml

from halfcar_controller import registry
from halfcar_controller.controller_node import CONTROLLER_NODE_PARAMETERS, ControllerNode
from halfcar_plant.parameters import PLANT_PARAMETERS, ParameterError, resolve
from halfcar_plant.plant_node import PLANT_NODE_PARAMETERS, PlantNode, spin_until_stopped
from halfcar_plant.plant_node import StopRequest
from road_profile.profiles import ROAD_PARAMETERS
from road_profile.road_node import ROAD_NODE_PARAMETERS, RoadNode

from .config import check_nodes, load_params_file, overrides_for
from .scenarios import PRESETS, RunSpec

DEFAULT_NAMESPACE = '/halfcar'

RECORDED_TOPICS = ('road/profile', 'body/accel', 'body/corners', 'suspension/deflection',
                   'tyre/load', 'state', 'actuator/force')
"""The seven SPEC topics a run records (the keys of ``bagio.TOPICS``; /clock is not)."""


def _split(values: dict, specs) -> tuple[dict, dict]:
    names = {s.name for s in specs}
    return ({k: v for k, v in values.items() if k not in names},
            {k: v for k, v in values.items() if k in names})


def _plain(values: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}


def run_parameters(controller: str, road: str, duration: float | None = None,
                   params_file: str | None = None, record: bool = False) -> dict[str, dict]:
    """Every node's parameters for one run, validated: ``{node_name: {param: value}}``.

    The road preset (`scenarios.PRESETS`), the plant's ``a + b`` as the road's
    wheelbase, the plant's ``force_limit`` as the controller's default, its
    ``rate_hz`` and ``mode`` for the road and ``1 / rate_hz`` as the
    controller's ``sample_time`` are filled in as in `scenarios.build`;
    `params_file` (a ROS 2 parameter file) overrides.  Road and controller use
    sim time in lockstep.

    Raises
    ------
    ParameterError
        For an unknown node or parameter, or a value out of range.
    """
    entry = registry.get(controller)
    ctrl_node = entry.node_name
    tables = {
        'plant_node': PLANT_PARAMETERS + PLANT_NODE_PARAMETERS,
        'road_node': ROAD_PARAMETERS + ROAD_NODE_PARAMETERS,
        ctrl_node: entry.parameters + CONTROLLER_NODE_PARAMETERS,
    }
    sources = [load_params_file(params_file)] if params_file else []
    check_nodes(tables, *sources)
    user = {}
    for node, specs in tables.items():
        given = overrides_for(node, *sources, accepted=[s.name for s in specs])
        resolve(specs, given, node=node)            # unknown names and ranges, early
        user[node] = given
    plant_core, plant_extra = _split(user['plant_node'], PLANT_NODE_PARAMETERS)
    road_core, road_extra = _split(user['road_node'], ROAD_NODE_PARAMETERS)
    ctrl_core, ctrl_extra = _split(user[ctrl_node], CONTROLLER_NODE_PARAMETERS)
    if duration is None:
        duration = plant_extra.pop('duration', None)
    spec = RunSpec(controller, road, duration, plant=plant_core, road_params=road_core,
                   controller_params=ctrl_core)
    plant = resolve(PLANT_PARAMETERS, plant_core, node='plant_node')
    rate_hz, mode = plant['rate_hz'], plant['mode']
    for name, value in (('rate_hz', rate_hz), ('mode', mode)):
        if name in road_extra and road_extra[name] != value:
            raise ParameterError(f'road_node.{name} = {road_extra[name]!r} differs from '
                                 f'plant_node.{name} = {value!r}: expected the same value')
    plant_node = {**plant, **resolve(PLANT_NODE_PARAMETERS, {
        **plant_extra, 'duration': spec.resolved_duration(), 'wait_for_recorder': record},
        node='plant_node')}
    road_node = resolve(ROAD_PARAMETERS, spec.road_values(), node='road_node')
    road_node.update(mode=mode, rate_hz=rate_hz)
    ctrl = resolve(entry.parameters, {'force_limit': plant['force_limit'], **ctrl_core},
                   node=ctrl_node)
    entry.factory(ctrl)                             # combinations the factory refuses
    ctrl.update(resolve(CONTROLLER_NODE_PARAMETERS,
                        {'sample_time': 1.0 / rate_hz, **ctrl_extra}, node=ctrl_node))
    sim_time = mode == 'lockstep'
    return {
        'plant_node': _plain(plant_node),
        'road_node': {**_plain(road_node), 'use_sim_time': sim_time},
        ctrl_node: {**_plain(ctrl), 'use_sim_time': sim_time},
    }


def write_parameters_file(path: str | Path, params: dict[str, dict],
                          namespace: str = DEFAULT_NAMESPACE) -> Path:
    """Write `params` as a ROS 2 parameter file with fully qualified node names.

    A bare ``plant_node:`` key would only match a node in the root namespace;
    ``/halfcar/plant_node:`` matches the node that ``-r __ns:=/halfcar`` puts there.
    """
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    doc = {f'{ns}/{node}': {'ros__parameters': values} for node, values in params.items()}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False))
    return path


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
    return 0


if __name__ == '__main__':
    sys.exit(main())
