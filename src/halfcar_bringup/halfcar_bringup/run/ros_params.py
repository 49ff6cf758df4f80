"""The parameter file of one ROS run, built from the tables the embedded graph uses.

ROS-free: ``halfcar_composed --write-params``, ``run_graph.sh`` and the launch
file all write their nodes' parameters through `run_parameters`, so a ROS run
and ``halfcar run`` of the same preset and overrides get the same values.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import yaml

from halfcar_controller import registry
from halfcar_controller.base import CONTROLLER_NODE_PARAMETERS
from halfcar_plant.parameters import (PLANT_NODE_PARAMETERS, PLANT_PARAMETERS, ParameterError,
                                      resolve)
from halfcar_plant.qos import recorder_overrides
from halfcar_plant.stability import check_integrable
from road_profile.parameters import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS

from halfcar_bringup.run.param_files import check_nodes, load_params_file, overrides_for
from halfcar_bringup.run.spec import RunSpec
from halfcar_plant.topics import TOPICS

DEFAULT_NAMESPACE = '/halfcar'

RECORDED_TOPICS: tuple[str, ...] = tuple(TOPICS)
"""The seven SPEC topics a run records (/clock is not)."""


def _split(values: dict, specs) -> tuple[dict, dict]:
    names = {s.name for s in specs}
    return ({k: v for k, v in values.items() if k not in names},
            {k: v for k, v in values.items() if k in names})


def _plain(values: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}


def run_parameters(controller: str, road: str, duration: float | None = None,
                   params_file: str | None = None, record: bool = False,
                   sources: Sequence[dict[str, dict]] = ()) -> dict[str, dict]:
    """Every node's parameters for one run, validated: ``{node_name: {param: value}}``.

    The road preset (`scenarios.PRESETS`), the plant's ``a + b`` as the road's
    wheelbase, the plant's ``force_limit`` as the controller's default, its
    ``rate_hz`` and ``mode`` for the road and ``1 / rate_hz`` as the
    controller's ``sample_time`` are filled in as in `scenarios.build`;
    `params_file` (a ROS 2 parameter file) overrides, then `sources` (per-node
    override mappings, e.g. from ``--set``).  Road and controller use sim time
    (the plant's ``/clock``) in both modes.

    Raises
    ------
    ParameterError
        For an unknown node or parameter, a value out of range, or a plant
        whose stiffest mode RK4 at ``rate_hz`` cannot integrate.
    """
    entry = registry.get(controller)
    ctrl_node = entry.node_name
    tables = {
        'plant_node': PLANT_PARAMETERS + PLANT_NODE_PARAMETERS,
        'road_node': ROAD_PARAMETERS + ROAD_NODE_PARAMETERS,
        ctrl_node: entry.parameters + CONTROLLER_NODE_PARAMETERS,
    }
    sources = ([load_params_file(params_file)] if params_file else []) + list(sources)
    others = {e.node_name: e.parameters + CONTROLLER_NODE_PARAMETERS
              for e in registry.CONTROLLERS.values() if e.node_name != ctrl_node}
    check_nodes([*tables, *others], *sources)
    for node, specs in others.items():  # a shared file may tune every controller: check all
        resolve(specs, overrides_for(node, *sources, accepted=[s.name for s in specs]), node=node)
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
    check_integrable(plant)                         # what RK4 at rate_hz can follow
    rate_hz, mode = plant['rate_hz'], plant['mode']
    for name, value in (('rate_hz', rate_hz), ('mode', mode)):
        if name in road_extra and road_extra[name] != value:
            raise ParameterError(f'road_node.{name} = {road_extra[name]!r} differs from '
                                 f'plant_node.{name} = {value!r}: expected the same value')
    plant_node = {**plant, **resolve(PLANT_NODE_PARAMETERS, {
        **plant_extra, 'duration': spec.resolved_duration(), 'wait_for_recorder': record},
        node='plant_node')}
    if 'duration' in road_extra and road_extra['duration'] != plant_node['duration']:
        raise ParameterError(f'road_node.duration = {road_extra["duration"]!r} differs from '
                             f'plant_node.duration = {plant_node["duration"]!r}: expected the '
                             'same value')
    road_node = resolve(ROAD_PARAMETERS, spec.road_values(), node='road_node')
    road_node.update(mode=mode, rate_hz=rate_hz, duration=plant_node['duration'])
    ctrl = resolve(entry.parameters, {'force_limit': plant['force_limit'], **ctrl_core},
                   node=ctrl_node)
    entry.factory(ctrl)                             # combinations the factory refuses
    ctrl.update(resolve(CONTROLLER_NODE_PARAMETERS,
                        {'sample_time': 1.0 / rate_hz, **ctrl_extra}, node=ctrl_node))
    return {   # one time base in both modes: the plant's /clock (realtime paces it by the wall)
        'plant_node': _plain(plant_node),
        'road_node': {**_plain(road_node), 'use_sim_time': True},
        ctrl_node: {**_plain(ctrl), 'use_sim_time': True},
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


def embedded_spec(controller: str, road: str, params: dict[str, dict]) -> RunSpec:
    """The embedded graph's `RunSpec` for the node parameters `params` of `run_parameters`."""
    entry = registry.get(controller)
    plant = params['plant_node']
    return RunSpec(
        controller, road, plant['duration'],
        plant={s.name: plant[s.name] for s in PLANT_PARAMETERS},
        road_params={s.name: params['road_node'][s.name] for s in ROAD_PARAMETERS},
        controller_params={s.name: params[entry.node_name][s.name] for s in entry.parameters})


def write_recorder_qos(path: str | Path, namespace: str = DEFAULT_NAMESPACE) -> Path:
    """``ros2 bag record --qos-profile-overrides-path`` file: the graph's QoS on every topic."""
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    doc = recorder_overrides([f'{ns}/{topic}' for topic in RECORDED_TOPICS])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False))
    return path
