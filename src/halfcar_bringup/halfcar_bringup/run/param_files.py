"""ROS 2 parameter files and ``--set`` overrides for the embedded graph.

The embedded graph reads the same YAML files that ``ros2 run ... --ros-args
--params-file`` and the launch file pass to the nodes: ``node_name:`` (or
``/**:``, or a namespaced ``/halfcar/node_name:``) -> ``ros__parameters:`` ->
values.  The values are validated later, against each node's ParamSpec table.

Node keys follow rcl's rules for the graph's namespace `NAMESPACE`: ``*``
stands for one name, ``**`` for any number; a key for another namespace
(``/other/plant_node``) does not apply and is reported as a note; nested keys
(``halfcar: plant_node: ros__parameters:``) are namespace levels.  A bare
``plant_node`` (which ROS would match only in the root namespace) is accepted
as the node of this graph.  Two keys of one file that reach the same node and
give one parameter different values are refused: there is no silent file order.

Files are loaded with limits (`MAX_BYTES`, `MAX_DEPTH`, `MAX_NODES` counting
every alias as the size of what it repeats), so a billion-laughs file or a
5,000-deep nesting is refused at once with one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import yaml

from halfcar_plant.param_keys import glob_match
from halfcar_plant.parameters import ParameterError, parse_value, shown

NAMESPACE = '/halfcar'
"""The graph's namespace (``run.ros_params.DEFAULT_NAMESPACE``)."""

MAX_BYTES = 1 << 20
"""Largest parameter file [bytes]."""
MAX_DEPTH = 32
"""Deepest nesting of YAML collections."""
MAX_NODES = 100_000
"""Most YAML nodes after expanding aliases."""

_Loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def _one_line(err: Exception) -> str:
    text = ' '.join(str(err).split()).replace(' in "<unicode string>",', ' at')
    return text if len(text) <= 200 else text[:197] + '...'


def _check_shape(text: str, what: str) -> None:
    """Refuse YAML deeper than MAX_DEPTH or larger than MAX_NODES once aliases are expanded.

    Works on the event stream (flat, no recursion), before anything is built.
    """
    sizes: dict[str, int] = {}  # anchor -> values it stands for
    stack: list[list] = []      # open collections: [values so far, anchor]
    expanded = 0
    for ev in yaml.parse(text, Loader=_Loader):
        if isinstance(ev, yaml.CollectionStartEvent):
            stack.append([1, ev.anchor])
            expanded += 1
            if len(stack) > MAX_DEPTH:
                raise ParameterError(f'{what}: YAML nested deeper than {MAX_DEPTH} levels')
            continue
        if isinstance(ev, yaml.CollectionEndEvent):
            n, anchor = stack.pop()
        elif isinstance(ev, yaml.ScalarEvent):
            n, anchor = 1, ev.anchor
            expanded += 1
        elif isinstance(ev, yaml.AliasEvent):
            n, anchor = sizes.get(ev.anchor, 1), None
            expanded += n
        else:
            continue
        if anchor:
            sizes[anchor] = n
        if stack:
            stack[-1][0] += n
        if expanded > MAX_NODES:
            raise ParameterError(f'{what}: YAML of more than {MAX_NODES} values once its '
                                 'aliases are expanded (a "billion laughs" file?)')


def compose_limited(text: str, what: str) -> yaml.Node | None:
    """The YAML node tree of `text`, within the limits; `what` names the source in errors."""
    if len(text) > MAX_BYTES:
        raise ParameterError(f'{what}: larger than {MAX_BYTES} bytes')
    try:
        _check_shape(text, what)
        return yaml.compose(text, Loader=_Loader)
    except yaml.YAMLError as err:
        raise ParameterError(f'{what}: not valid YAML ({_one_line(err)})') from None


def construct(node: yaml.Node, what: str) -> Any:
    """The Python value of one composed YAML node (safe tags only)."""
    try:
        return yaml.SafeLoader('').construct_object(node, deep=True)
    except (yaml.YAMLError, ValueError, OverflowError) as err:
        raise ParameterError(f'{what}: cannot read {shown(node.value)[:60]} '
                             f'({_one_line(err)})') from None


def load_yaml_limited(text: str, what: str) -> Any:
    """`yaml.safe_load` within the limits, every error one `ParameterError` line."""
    node = compose_limited(text, what)
    return None if node is None else construct(node, what)


def _read_text(path: Path, what: str) -> str:
    try:
        with path.open('rb') as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise ParameterError(f'{what}: cannot read the file ({err.strerror})') from None
    if len(data) > MAX_BYTES:
        raise ParameterError(f'{what}: larger than {MAX_BYTES} bytes')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ParameterError(f'{what}: not a text file (byte {err.start} is not UTF-8)') from None


def path_text(path: str | Path) -> str:
    """A path as messages show it: whole up to 200 characters, cut beyond."""
    text = str(path)
    return text if len(text) <= 200 else f'{text[:160]}... ({len(text)} characters)'


def node_of(key: str, namespace: str = NAMESPACE) -> str | None:
    """The node that parameter-file key `key` addresses in `namespace`.

    Returns a node name, ``'/**'`` for every node of the namespace, or None
    when the key is for another namespace.
    """
    key = str(key).strip()
    if not key.startswith('/'):
        return '/**' if key in ('*', '**') else key
    parts = [p for p in key.split('/') if p]
    if not parts:
        return None
    ns = [p for p in namespace.split('/') if p]
    head, last = parts[:-1], parts[-1]
    if last == '**':
        hit = any(glob_match(head, ns[:k]) for k in range(len(ns) + 1))
        return '/**' if hit else None
    if not glob_match(head, ns):
        return None
    return '/**' if last == '*' else last


def _pairs(node: yaml.Node, what: str) -> list[tuple[str, yaml.Node]]:
    """Keys and value nodes of a mapping node; refuses non-scalar and repeated keys."""
    if not isinstance(node, yaml.MappingNode):
        raise ParameterError(f'{what}: expected a mapping')
    seen: set[str] = set()
    out = []
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise ParameterError(f'{what}: a key is not a name')
        name = str(k.value)
        if name in seen:
            raise ParameterError(f'{what}: {shown(name)} appears twice')
        seen.add(name)
        out.append((name, v))
    return out


def _entries(root: yaml.Node, what: str):
    """(key, ros__parameters node) of every node entry; nested keys are namespace levels.

    ``halfcar: {plant_node: {ros__parameters: ...}}`` is ``/halfcar/plant_node``, as in rcl.
    """
    todo = [((), root)]
    while todo:
        path, node = todo.pop(0)
        where = f'{what}: {shown("/".join(path))}' if path else f'{what}: the top level'
        pairs = _pairs(node, where)
        names = [k for k, _ in pairs]
        if path and 'ros__parameters' in names:
            params = dict(pairs)['ros__parameters']
            if len(names) > 1:
                others = ', '.join(shown(n) for n in names if n != 'ros__parameters')
                raise ParameterError(f'{where}: {others} beside ros__parameters: expected '
                                     'ros__parameters only')
            if isinstance(params, yaml.ScalarNode) and params.tag.endswith(':null'):
                continue
            if not isinstance(params, yaml.MappingNode):
                raise ParameterError(f'{where} must hold a ros__parameters mapping')
            key = path[0] if len(path) == 1 else '/' + '/'.join(p.strip('/') for p in path)
            yield key, params
            continue
        for k, v in pairs:
            if not isinstance(v, yaml.MappingNode):
                raise ParameterError(f'{what}: {shown("/".join((*path, k)))} must hold a '
                                     'ros__parameters mapping')
            todo.append(((*path, k), v))


def load_params_file(path: str | Path, notes: list[str] | None = None,
                     namespace: str = NAMESPACE) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides from a ROS 2 parameter file.

    ``/**`` entries apply to every node and come first, so that a node's own
    entry wins (the rule of rclpy's parameter files).  Entries for another
    namespace are left out, with one line each appended to `notes`.
    """
    path = Path(path)
    what = f'--params {path_text(path)}'
    root = compose_limited(_read_text(path, what), what)
    if root is None:
        return {}
    nodes: dict[str, dict[str, Any]] = {}
    origin: dict[tuple[str, str], str] = {}
    for key, params_node in _entries(root, what):
        name = node_of(key, namespace)
        if name is None:
            if notes is not None:
                notes.append(f'{what}: {key!r} is not in namespace {namespace}: not applied')
            continue
        target = nodes.setdefault(name, {})
        for pname, vnode in _pairs(params_node, f'{what}: {shown(key)}.ros__parameters'):
            value = construct(vnode, f'{what}: {name}.{pname}')
            first = origin.setdefault((name, pname), key)
            if first != key and target[pname] != value:
                raise ParameterError(
                    f'{what}: {name}.{pname} is given by both {first!r} and {key!r} with '
                    'different values: keep one')
            target[pname] = value
    if '/**' in nodes:  # first, so that a node's own entry wins
        nodes = {'/**': nodes.pop('/**'), **nodes}
    return nodes


def parse_set(items: Iterable[str], namespace: str = NAMESPACE) -> dict[str, dict[str, Any]]:
    """``NODE.PARAM=VALUE`` strings (``--set``) as per-node overrides.

    NODE may be fully qualified (``/halfcar/plant_node``), as in parameter files;
    VALUE is read by `parse_value`, the reader of ``halfcar sweep --grid`` values.
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition('=')
        node, dot, param = key.strip().rpartition('/')[2].partition('.')
        prefix = key.strip()[:len(key.strip()) - len(node + dot + param)]
        what = f'--set {shown(item)[1:-1]}'
        if not sep or not dot or not node or not param:
            raise ParameterError(f'{what}: expected NODE.PARAM=VALUE, '
                                 'e.g. plant_node.sprung_mass=550')
        name = node_of(prefix + node, namespace)
        if name is None:
            raise ParameterError(f'{what}: {prefix + node} is not in namespace {namespace}')
        out.setdefault(name, {})[param.strip()] = parse_value(text, what)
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
                raise ParameterError(f'{shown(node)[1:-1]} is not a node of this graph: '
                                     f'expected one of {", ".join(sorted(known - {"/**"}))}')
