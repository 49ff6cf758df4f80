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

"""Declare `ParamSpec` tables as ROS 2 parameters (the one place that does it).

Every node of the graph calls `SpecParameters` with the same spec tables the
embedded graph validates YAML against (``PLANT_PARAMETERS``,
``ROAD_PARAMETERS``, a controller entry's ``parameters``), so a value is
accepted or refused with the same message in both.

* Each spec becomes a parameter with a ``ParameterDescriptor``: description,
  ``read_only``, a ``FloatingPointRange``/``IntegerRange`` for numbers and
  ``additional_constraints`` stating the allowed set (string choices, pair
  length) in words.
* The start-up value (default, or the ``--params-file``/``-p`` override) is
  validated by ``ParamSpec.validate`` *before* it is declared; a bad or unknown
  value raises `ParameterError` with one line naming the parameter, the value
  and the allowed range, and the node refuses to start.
* At run time ``ros2 param set`` goes through rclpy's descriptor checks, then
  through ``ParamSpec.validate`` and an optional cross-check (e.g. "does the
  controller factory accept these gains?"); a refusal carries the reason.
  Integers given for double parameters are promoted (``ros2 param set ... kp 20``
  means 20.0).

rclpy API used (jazzy): ``Node.declare_parameter(name, value, descriptor,
ignore_override)``, ``Node.has_parameter``, ``add_pre_set_parameters_callback``,
``add_on_set_parameters_callback`` returning ``SetParametersResult``,
``add_post_set_parameters_callback`` (ros2/rclpy: rclpy/rclpy/node.py).
"""

from __future__ import annotations

import array
import sys
from typing import Any, Callable, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter

from halfcar_plant.parameters import BOOL, DOUBLE, DOUBLE_PAIR, INTEGER, STRING
from halfcar_plant.parameters import ParameterError, ParamSpec

_DOUBLE_MAX = sys.float_info.max
_INT64_MAX = 2**63 - 1

IGNORED_PREFIXES = ('qos_overrides.',)
"""Overrides rclpy itself may consume (QoS overriding options): never "unknown"."""


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of `spec` (the type is inferred by rclpy from the value)."""
    desc = ParameterDescriptor()
    desc.description = spec.description
    desc.read_only = bool(spec.read_only)
    desc.additional_constraints = spec.allowed()
    if spec.kind == DOUBLE and (spec.low is not None or spec.high is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-_DOUBLE_MAX if spec.low is None else float(spec.low),
            to_value=_DOUBLE_MAX if spec.high is None else float(spec.high),
            step=0.0)]
    elif spec.kind == INTEGER and (spec.low is not None or spec.high is not None):
        desc.integer_range = [IntegerRange(
            from_value=-_INT64_MAX if spec.low is None else int(spec.low),
            to_value=_INT64_MAX if spec.high is None else int(spec.high),
            step=0)]
    return desc


def to_python(value: Any) -> Any:
    """A parameter value as plain Python (``array.array`` and tuples become lists)."""
    if isinstance(value, (array.array, tuple)):
        return list(value)
    return value


def to_ros(spec: ParamSpec, value: Any) -> Any:
    """A validated value in the Python type rclpy maps to the spec's parameter type."""
    if spec.kind == DOUBLE:
        return float(value)
    if spec.kind == DOUBLE_PAIR:
        return [float(v) for v in value]
    if spec.kind == INTEGER:
        return int(value)
    if spec.kind == BOOL:
        return bool(value)
    if spec.kind == STRING:
        return str(value)
    raise ParameterError(f'{spec.name}: unknown parameter kind {spec.kind!r}')


def _overrides(node) -> Mapping[str, Parameter] | None:
    # rclpy has no public accessor for the start-up overrides (params files, -p);
    # Node keeps them in ``_parameter_overrides`` (name -> Parameter) since Dashing
    # (ros2/rclpy: rclpy/rclpy/node.py, Node.__init__).  Without it we fall back to
    # declaring with overrides and re-phrasing rclpy's refusal.
    overrides = getattr(node, '_parameter_overrides', None)
    return overrides if isinstance(overrides, Mapping) else None


def _table(tables: Iterable[Iterable[ParamSpec]]) -> dict[str, ParamSpec]:
    table: dict[str, ParamSpec] = {}
    for specs in tables:
        for spec in specs:
            if spec.name in table:
                raise ParameterError(f'parameter {spec.name} is declared twice')
            table[spec.name] = spec
    return table


def declare_specs(node, table: Mapping[str, ParamSpec]) -> dict[str, Any]:
    """Declare every spec of `table` on `node`; return the validated start-up values.

    Raises
    ------
    ParameterError
        For an out-of-range, mistyped or unknown start-up value; the message
        names ``node.parameter``, the value and the allowed range.
    """
    where = node.get_name()
    overrides = _overrides(node)
    values: dict[str, Any] = {}
    for name, spec in table.items():
        raw = spec.default
        if overrides is not None and name in overrides:
            raw = to_python(overrides[name].value)
        value = spec.validate(raw, node=where)
        try:
            node.declare_parameter(name, to_ros(spec, value), descriptor(spec),
                                   ignore_override=overrides is not None)
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise ParameterError(f'{where}.{name}: {exc}; expected {spec.allowed()}') from None
        if overrides is None:
            value = spec.validate(to_python(node.get_parameter(name).value), node=where)
        values[name] = value
    if overrides is not None:
        unknown = sorted(n for n in overrides
                         if not node.has_parameter(n) and not n.startswith(IGNORED_PREFIXES))
        if unknown:
            raise ParameterError(
                f'{where}.{unknown[0]} is not a parameter of {where}: expected one of '
                f'{", ".join(sorted(table))}')
    return values


class SpecParameters:
    """The declared parameters of one node, validated by their specs at start and on set.

    Parameters
    ----------
    node : rclpy.node.Node
    *tables : iterables of ParamSpec
        Declared in order; names must be unique across tables.
    check : callable(values) -> None, optional
        Cross-check of a candidate set of values (all parameters of the
        tables) at run time; raise `ParameterError` or `ValueError` to refuse.
    on_change : callable(changed_names, values) -> None, optional
        Called after a successful ``ros2 param set`` with the new values.

    Attributes
    ----------
    values : dict
        Current validated values, by name (pairs are tuples).
    """

    def __init__(self, node, *tables: Iterable[ParamSpec],
                 check: Callable[[dict], None] | None = None,
                 on_change: Callable[[set, dict], None] | None = None):
        self._node = node
        self.table = _table(tables)
        self.values = declare_specs(node, self.table)
        self._check = check
        self._on_change = on_change
        # Registered after declaration: declare_parameter() would call them too.
        node.add_pre_set_parameters_callback(self.pre_set_callback)
        node.add_on_set_parameters_callback(self.on_set_callback)
        node.add_post_set_parameters_callback(self.post_set_callback)

    def pre_set_callback(self, parameters: list) -> list:
        """Promote integers given for double (pair) parameters, as YAML would."""
        out = []
        for p in parameters:
            spec = self.table.get(p.name)
            if spec is not None and spec.kind == DOUBLE and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif (spec is not None and spec.kind == DOUBLE_PAIR
                    and p.type_ == Parameter.Type.INTEGER_ARRAY):
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out

    def candidate(self, parameters: list) -> dict[str, Any]:
        """Current values with `parameters` applied, each validated (raises `ParameterError`)."""
        values = dict(self.values)
        where = self._node.get_name()
        for p in parameters:
            spec = self.table.get(p.name)
            if spec is not None:
                values[p.name] = spec.validate(to_python(p.value), node=where)
        return values

    def on_set_callback(self, parameters: list) -> SetParametersResult:
        """Refuse a value its spec (or the cross-check) does not allow, with the reason."""
        if not any(p.name in self.table for p in parameters):
            return SetParametersResult(successful=True)
        try:
            values = self.candidate(parameters)
            if self._check is not None:
                self._check(values)
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def post_set_callback(self, parameters: list) -> None:
        """Take accepted values and tell the node which changed (a value set to itself is no
        change: the controller keeps its state)."""
        new = self.candidate(parameters)
        changed = {p.name for p in parameters
                   if p.name in self.table and new[p.name] != self.values[p.name]}
        self.values = new
        if not changed:
            return
        if self._on_change is not None:
            self._on_change(changed, dict(self.values))
