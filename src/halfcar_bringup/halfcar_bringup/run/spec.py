"""`RunSpec`: everything that defines one run, resolved once from its sources and frozen.

The sources are what a caller has: a road preset, ROS 2 parameter files and
``--set`` overrides (per-node mappings, later winning), a sweep point, or a
recorded bag (`RunSpec.from_bag`, the replay).  `RunSpec.from_sources`
validates them against every node's ParamSpec table (unknown nodes and
names, ranges, the rules between nodes, what RK4 at ``rate_hz`` can
integrate, combinations only a controller's factory can judge) and keeps the
result: `nodes` is the parameter set a ROS run of the same inputs gets, and
nothing below looks a parameter up again.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

from halfcar_controller import registry
from halfcar_controller.base import CONTROLLER_NODE_PARAMETERS
from halfcar_controller.registry import ControllerEntry
from halfcar_plant.model import VehicleParams
from halfcar_plant.parameters import (PLANT_NODE_PARAMETERS, PLANT_PARAMETERS, ParameterError,
                                      resolve, shown)
from halfcar_plant.plant import Plant
from halfcar_plant.stability import check_integrable
from road_profile.factory import road_from_values
from road_profile.parameters import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS

from halfcar_bringup.run.param_files import check_nodes, overrides_for
from halfcar_bringup.run.presets import PRESETS, Window
from halfcar_bringup.run.recorded import Recording, recorded_plant, recorded_speed

MAX_DURATION = 3600.0
"""Longest run [s]."""

Sources = Sequence[Mapping[str, Mapping[str, Any]]]
"""Per-node overrides ``{node: {param: value}}``, later sources winning (`param_files`)."""


def _plain(values: Mapping[str, Any]) -> dict[str, Any]:
    """Pairs as lists, as a YAML parameter file holds them."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}


@functools.lru_cache(maxsize=64)
def _vehicle_of(values: tuple) -> VehicleParams:
    return VehicleParams.from_values(dict(values))


def _vehicle(values: Mapping[str, Any]) -> VehicleParams:
    """`VehicleParams` of plant `values`, one object for equal values (frozen, and its
    coefficient vector cached inside: the runs of a sweep point share it)."""
    try:
        return _vehicle_of(tuple(values.items()))
    except TypeError:   # a value that does not hash
        return VehicleParams.from_values(values)


def _duration(value, default: float) -> float:
    d = default if value is None else value
    try:
        d = float(d)
    except (TypeError, ValueError):
        d = math.nan
    if not math.isfinite(d) or d <= 0.0 or d > MAX_DURATION:
        raise ParameterError(f'duration = {value!r} is not allowed: expected a number of '
                             f'seconds in (0, {MAX_DURATION:g}]')
    return d


def _same(node: str, name: str, value, plant_value) -> None:
    if value != plant_value:
        raise ParameterError(f'{node}.{name} = {value!r} differs from plant_node.{name} = '
                             f'{plant_value!r}: expected the same value')


@dataclass(frozen=True)
class RunSpec:
    """One run: the controller, the road, every node's validated parameters, the window.

    Build it with `from_sources` (a preset road) or `from_bag` (a recorded road);
    the fields are then final.  Pairs are tuples in `nodes`;
    `node_parameters` gives the lists a parameter file holds.
    """

    entry: ControllerEntry
    road: str
    """the road preset's name (a replay: the recorded bag's, or '' when it has none)"""
    duration: float
    """simulated time [s]"""
    nodes: Mapping[str, Mapping[str, Any]]
    """every node's parameters, resolved: ``{'plant_node': {...}, 'road_node': {...}, 'pid_node':
    {...}}``"""
    window: Window
    recorded: Recording | None = None
    """a replay: the bag's road and metadata (its road drives the run in place of road_node)"""

    # -- building ---------------------------------------------------------------------------

    @classmethod
    def from_sources(cls, controller: str, road: str, duration: float | None = None,
                     sources: Sources = (), *, record: bool = False,
                     plant: Mapping[str, Any] | None = None,
                     road_params: Mapping[str, Any] | None = None,
                     controller_params: Mapping[str, Any] | None = None) -> 'RunSpec':
        """The run of `controller` on preset `road`, validated once.

        `sources` are per-node overrides (``--params`` files, then ``--set``);
        `plant`, `road_params` and `controller_params` are a last source for the
        three nodes.  `duration` [s] defaults to ``plant_node.duration`` of the
        sources, else the preset's.  `record` sets ``wait_for_recorder`` (ROS).

        Raises
        ------
        ValueError
            (a `ParameterError` for a parameter) naming what is wrong and what is allowed.
        """
        entry = registry.get(controller)
        if road not in PRESETS:
            raise ValueError(f'road {road!r} is not known: expected one of {", ".join(PRESETS)}')
        preset = PRESETS[road]
        if duration is not None:
            _duration(duration, preset.duration)
        ctrl_node = entry.node_name
        last = {'plant_node': dict(plant or {}), 'road_node': dict(road_params or {}),
                ctrl_node: dict(controller_params or {})}
        sources = [*sources, {k: v for k, v in last.items() if v}]
        tables = {
            'plant_node': PLANT_PARAMETERS + PLANT_NODE_PARAMETERS,
            'road_node': ROAD_PARAMETERS + ROAD_NODE_PARAMETERS,
            ctrl_node: entry.parameters + CONTROLLER_NODE_PARAMETERS,
        }
        others = {e.node_name: e.parameters + CONTROLLER_NODE_PARAMETERS
                  for e in registry.CONTROLLERS.values() if e.node_name != ctrl_node}
        check_nodes([*tables, *others], *sources)
        for node, specs in others.items():  # a shared file may tune every controller: check all
            resolve(specs, overrides_for(node, *sources, accepted=[s.name for s in specs]),
                    node=node)
        given = {node: overrides_for(node, *sources, accepted=[s.name for s in specs])
                 for node, specs in tables.items()}
        node_only = {s.name: s for s in PLANT_NODE_PARAMETERS}
        for name in ('duration', 'wait_for_recorder'):   # given, then set by the run itself
            if name in given['plant_node']:
                node_only[name].validate(given['plant_node'][name], 'plant_node')
        if duration is None:
            duration = given['plant_node'].get('duration')
        given['plant_node'] = {**given['plant_node'], 'wait_for_recorder': record,
                               'duration': _duration(duration, preset.duration)}
        defaults = {   # what one node takes from another, unless given
            'road_node': {**preset.road},
            ctrl_node: {},
        }
        resolved = {}
        for node, specs in tables.items():   # each table once, in the order of the graph
            resolved[node] = resolve(specs, {**defaults.get(node, {}), **given[node]}, node=node)
            if node == 'plant_node':
                p = resolved[node]
                defaults['road_node']['wheelbase'] = p['a'] + p['b']
                defaults[ctrl_node].update(force_limit=p['force_limit'],
                                           sample_time=1.0 / p['rate_hz'])
            elif node == 'road_node':   # a controller that previews the road knows V
                own = {s.name for s in entry.parameters}
                defaults[ctrl_node].update({k: resolved[node][k] for k in ('speed', 'wheelbase')
                                            if k in own})
        plant_node, ctrl = resolved['plant_node'], resolved[ctrl_node]
        check_integrable({s.name: plant_node[s.name] for s in PLANT_PARAMETERS})
        duration, rate_hz = plant_node['duration'], plant_node['rate_hz']
        road_node = {s.name: resolved['road_node'][s.name] for s in ROAD_PARAMETERS}
        for name in ('mode', 'rate_hz', 'duration'):   # the road follows the plant's clock
            if name in given['road_node']:
                _same('road_node', name, resolved['road_node'][name], plant_node[name])
            road_node[name] = plant_node[name]
        if round(duration * rate_hz) < 1:
            raise ParameterError(f'duration = {shown(duration)} s is less than half a step '
                                 f'(dt = {1.0 / rate_hz:g} s): expected at least one step')
        entry.factory({s.name: ctrl[s.name] for s in entry.parameters})   # what it refuses
        nodes = {   # one time base in both modes: the plant's /clock (realtime paces it)
            'plant_node': plant_node,
            'road_node': {**road_node, 'use_sim_time': True},
            ctrl_node: {**ctrl, 'use_sim_time': True},
        }
        spec = cls(entry, road, duration, nodes, preset.window)
        road_from_values(spec.road_values, dt=spec.dt)       # what only the road can judge
        return spec

    @classmethod
    def from_bag(cls, bag: Path, controller: str, sources: Sources = ()) -> 'RunSpec':
        """`controller` on the road recorded in `bag`: the replay of ``halfcar replay``.

        The plant parameters stored in the bag come first, then `sources`, validated as
        for a run of the bag's road preset (sine for a bag without one); the window is
        the preset's (none without one); the duration is the bag's.
        """
        recorded = recorded_plant(bag)
        preset = recorded.preset if recorded.preset in PRESETS else 'sine'
        base = cls.from_sources(controller, preset, None,
                                [{'plant_node': recorded.plant}, *sources])
        road = Recording.read(recorded)
        duration = road.duration(base.dt)
        nodes = {**base.nodes, 'plant_node': {**base.nodes['plant_node'], 'duration': duration},
                 'road_node': {**base.nodes['road_node'], 'duration': duration}}
        window = PRESETS[recorded.preset].window if recorded.preset in PRESETS else Window()
        return cls(base.entry, recorded.preset or '', duration, nodes, window, road)

    def with_seed(self, seed: int) -> 'RunSpec':
        """The same run on road seed `seed` (checked against road_node's table)."""
        spec = next(s for s in ROAD_PARAMETERS if s.name == 'seed')
        road = {**self.nodes['road_node'], 'seed': spec.validate(seed, 'road_node')}
        return replace(self, nodes={**self.nodes, 'road_node': road})

    # -- what the parts read ----------------------------------------------------------------

    @property
    def controller(self) -> str:
        """The controller's registry name."""
        return self.entry.name

    @property
    def plant(self) -> dict[str, Any]:
        """The plant's core parameters (`PLANT_PARAMETERS`)."""
        node = self.nodes['plant_node']
        return {s.name: node[s.name] for s in PLANT_PARAMETERS}

    @property
    def road_values(self) -> dict[str, Any]:
        """The road's core parameters (`ROAD_PARAMETERS`)."""
        node = self.nodes['road_node']
        return {s.name: node[s.name] for s in ROAD_PARAMETERS}

    @property
    def controller_values(self) -> dict[str, Any]:
        """The controller's own parameters (its registry table)."""
        node = self.nodes[self.entry.node_name]
        return {s.name: node[s.name] for s in self.entry.parameters}

    @property
    def speed(self) -> float | None:
        """Road speed V [m/s]: the recorded run's (a replay; None if its bag does not say),
        else ``road_node.speed``."""
        if self.recorded is not None:
            return recorded_speed(self.recorded.metadata)
        return float(self.nodes['road_node']['speed'])

    @property
    def dt(self) -> float:
        """Step [s]: ``1 / plant_node.rate_hz``."""
        return 1.0 / self.nodes['plant_node']['rate_hz']

    @property
    def steps(self) -> int:
        """Steps of the run."""
        return int(round(self.duration / self.dt))

    @property
    def command_timeout(self) -> float:
        """The plant's command watchdog [s]."""
        return self.nodes['plant_node']['command_timeout']

    def build(self):
        """Fresh ``(road, plant, controller)`` cores of the run."""
        plant = Plant(_vehicle(self.plant), dt=self.dt)
        road = (self.recorded.road if self.recorded is not None
                else road_from_values(self.road_values, dt=self.dt))
        return road, plant, self.entry.factory(self.controller_values)

    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """Every node's parameters as a ROS 2 parameter file holds them (pairs as lists)."""
        return {node: _plain(values) for node, values in self.nodes.items()}

    def bag_metadata(self) -> dict[str, str]:
        """What a bag of this run carries, so that ``halfcar metrics`` can judge it alone."""
        if self.recorded is not None:   # the source bag's, with what the replay changed
            return {**self.recorded.metadata, 'halfcar.controller': self.controller,
                    'halfcar.replayed_from': str(self.recorded.bag),
                    'halfcar.plant_parameters': json.dumps(_plain(self.plant))}
        return {
            'halfcar.controller': self.controller,
            'halfcar.road': self.road,
            'halfcar.duration': repr(self.duration),
            'halfcar.plant_parameters': json.dumps(_plain(self.plant)),
            'halfcar.road_parameters': json.dumps(_plain(self.road_values)),
            'halfcar.controller_parameters': json.dumps(_plain(self.controller_values)),
            'halfcar.steady_state_from': json.dumps(self.window.steady_state_from),
        }
