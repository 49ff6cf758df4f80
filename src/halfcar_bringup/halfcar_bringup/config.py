"""ROS 2 parameter files and ``--set`` overrides for the embedded graph.

The embedded graph reads the same YAML files that ``ros2 run ... --ros-args
--params-file`` and the launch file pass to the nodes: ``node_name:`` (or
``/**:``, or a namespaced ``/halfcar/node_name:``) -> ``ros__parameters:`` ->
values.  The values are validated later, against each node's ParamSpec table.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import yaml

from halfcar_plant.parameters import ParameterError, parse_value


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides from a ROS 2 parameter file.

    ``/**`` entries apply to every node and come first, so that a node's own
    entry wins (the rule of rclpy's parameter files).
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ParameterError(f'--params {path}: cannot read the file ({err.strerror})') from None
    except yaml.YAMLError as err:
        text = str(err).replace('\n', ' ')
        raise ParameterError(f'--params {path}: not valid YAML ({text})') from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ParameterError(f'--params {path}: expected a mapping of node names')
    wildcard: dict[str, Any] = {}
    nodes: dict[str, dict[str, Any]] = {}
    for key, body in doc.items():
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters', {}), dict):
            raise ParameterError(f'--params {path}: {key!r} must hold a ros__parameters mapping')
        params = dict(body.get('ros__parameters') or {})
        name = str(key).rstrip('/').split('/')[-1]
        if str(key) in ('/**', '**'):
            wildcard.update(params)
        else:
            nodes.setdefault(name, {}).update(params)
    if wildcard:
        nodes['/**'] = wildcard
    return nodes


def parse_set(items: Iterable[str]) -> dict[str, dict[str, Any]]:
    """``NODE.PARAM=VALUE`` strings (``--set``) as per-node overrides."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition('=')
        node, dot, param = key.strip().partition('.')
        if not sep or not dot or not node or not param:
            raise ParameterError(f'--set {item!r}: expected NODE.PARAM=VALUE, '
                                 'e.g. plant_node.sprung_mass=550')
        out.setdefault(node, {})[param] = parse_value(text)
    return out


def overrides_for(node: str, *sources: dict[str, dict[str, Any]],
                  accepted: Iterable[str] | None = None) -> dict[str, Any]:
    """Merge the overrides of `node` from `sources`, later sources winning.

    ``/**`` values are kept only for names in `accepted` (a wildcard entry
    such as ``use_sim_time`` is not an error for nodes that lack it).
    """
    accepted = None if accepted is None else set(accepted)
    merged: dict[str, Any] = {}
    for src in sources:
        for name, value in src.get('/**', {}).items():
            if accepted is None or name in accepted:
                merged[name] = value
        merged.update(src.get(node, {}))
    merged.pop('use_sim_time', None)
    return merged


def check_nodes(known: Iterable[str], *sources: dict[str, dict[str, Any]]) -> None:
    """Refuse overrides addressed to a node that is not in the graph."""
    known = set(known) | {'/**'}
    for src in sources:
        for node in src:
            if node not in known:
                raise ParameterError(f'{node} is not a node of this graph: expected one of '
                                     f'{", ".join(sorted(known - {"/**"}))}')
