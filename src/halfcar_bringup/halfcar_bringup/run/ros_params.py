"""The parameter files of one ROS run: the nodes' parameters and the recorder's QoS.

ROS-free: ``halfcar_composed --write-params``, ``run_graph.sh`` and the launch
file all write their nodes' parameters through `run_parameters`, which is
`RunSpec.from_sources` (the builder of ``halfcar run``), so a ROS run and
``halfcar run`` of the same preset and overrides get the same values.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import yaml

from halfcar_controller import registry
from halfcar_plant.qos import recorder_overrides
from halfcar_plant.topics import TOPICS

from halfcar_bringup.run.param_files import load_params_file
from halfcar_bringup.run.spec import RunSpec

DEFAULT_NAMESPACE = '/halfcar'

RECORDED_TOPICS: tuple[str, ...] = tuple(TOPICS)
"""The seven SPEC topics a run records (/clock is not)."""


def run_parameters(controller: str, road: str, duration: float | None = None,
                   params_file: str | None = None, record: bool = False,
                   sources: Sequence[dict[str, dict]] = (),
                   standby: Sequence[str] = ()) -> dict[str, dict]:
    """Every node's parameters for one run, validated: ``{node_name: {param: value}}``.

    `params_file` (a ROS 2 parameter file) overrides the preset, then `sources`
    (per-node override mappings, e.g. from ``--set``); `record` makes the plant
    wait for a recorder.  `standby` names controllers started beside `controller`
    to take over by a lifecycle swap: each gets its section, validated as if it
    ran the graph (the file may address every one of them).  Raises
    `ParameterError` (a `ValueError`) as `RunSpec.from_sources` does.
    """
    everyone = [*([load_params_file(params_file)] if params_file else []), *sources]
    controllers = list(dict.fromkeys((controller, *standby)))
    nodes = {c: registry.get(c).node_name for c in controllers}

    def addressed_to(c):   # the sources without the other controllers' sections
        drop = set(nodes.values()) - {nodes[c]}
        return [{n: v for n, v in src.items() if n not in drop} for src in everyone]

    params = RunSpec.from_sources(controller, road, duration, addressed_to(controller),
                                  record=record).node_parameters()
    for c in controllers[1:]:
        params[nodes[c]] = RunSpec.from_sources(c, road, duration, addressed_to(c),
                                                record=record).node_parameters()[nodes[c]]
    return params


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


def write_recorder_qos(path: str | Path, namespace: str = DEFAULT_NAMESPACE) -> Path:
    """``ros2 bag record --qos-profile-overrides-path`` file: the graph's QoS on every topic."""
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    doc = recorder_overrides([f'{ns}/{topic}' for topic in RECORDED_TOPICS])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False))
    return path
