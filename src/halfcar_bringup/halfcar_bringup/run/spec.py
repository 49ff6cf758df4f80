"""The paper's three cases as presets, and one call that runs any of them.

``simulate`` is what ``halfcar run``, ``halfcar compare`` and the acceptance
tests call; ``simulate_batch`` runs several vehicles (and road seeds) in one
vectorised loop for robustness sweeps.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import Any, Mapping, Sequence

import numpy as np

from halfcar_controller import registry
from halfcar_plant.model import VehicleParams
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve
from halfcar_plant.plant import Plant
from road_profile.factory import road_from_values
from road_profile.parameters import ROAD_PARAMETERS

from halfcar_bringup.run.graph import GraphStats, run_graph
from halfcar_plant.rundata import RunBuffer, RunData


@dataclass(frozen=True)
class Scenario:
    """A road case of the paper: road_node overrides, duration and analysis window."""

    road: Mapping[str, Any]
    duration: float
    """simulated time [s]"""
    steady_state_from: float | None = None
    """start of the steady-state window [s], for periodic roads"""


PRESETS: dict[str, Scenario] = {
    'bump': Scenario({'profile': 'bump', 'speed': 15.0}, 3.0),
    'sine': Scenario({'profile': 'sine', 'speed': 15.0}, 10.0, steady_state_from=5.0),
    'random': Scenario({'profile': 'random', 'speed': 5.0, 'iso_class': 'D', 'seed': 1}, 20.0),
}
"""SPEC section 4: bump V 15 m/s 3 s; sine 10 s (steady state from 5 s); class D at 5 m/s 20 s."""

VEHICLE_GRID: tuple[dict[str, Any], ...] = tuple(
    {'sprung_mass': M, 'unsprung_mass': (mt, mt)}
    for M in (450.0, 500.0, 550.0) for mt in (27.0, 33.0))
"""The paper's mass ranges, corners of M in [450, 550] kg and m_t in [27, 33] kg, plus M = 500."""


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run: names and the per-node parameter overrides.

    Immutable: the resolved values (`plant_values`, `road_node_values`,
    `controller_values`, `resolved_duration`) are validated once, on first use, and
    kept; `build` and the runner read them and resolve nothing again.
    """

    controller: str
    road: str
    duration: float | None = None
    plant: dict[str, Any] = field(default_factory=dict)
    road_params: dict[str, Any] = field(default_factory=dict)
    controller_params: dict[str, Any] = field(default_factory=dict)

    def scenario(self) -> Scenario:
        """The preset named by `road`, or a `ValueError` naming the known ones."""
        try:
            return PRESETS[self.road]
        except KeyError:
            raise ValueError(f'road {self.road!r} is not known: expected one of '
                             f'{", ".join(PRESETS)}') from None

    @cached_property
    def plant_values(self) -> dict[str, Any]:
        """Every plant_node core parameter, validated (defaults filled in)."""
        return resolve(PLANT_PARAMETERS, self.plant, node='plant_node')

    def road_values(self) -> dict[str, Any]:
        """road_node parameters: the preset's, then the overrides; wheelbase follows a + b."""
        plant = self.plant_values
        values = {'wheelbase': plant['a'] + plant['b'], **self.scenario().road}
        values.update(self.road_params)
        return values

    @cached_property
    def road_node_values(self) -> dict[str, Any]:
        """Every road_node core parameter of the run, validated."""
        return resolve(ROAD_PARAMETERS, self.road_values(), node='road_node')

    @cached_property
    def controller_values(self) -> dict[str, Any]:
        """Every parameter of the controller's table, validated (force_limit from the plant)."""
        entry = registry.get(self.controller)
        return resolve(entry.parameters, {'force_limit': self.plant_values['force_limit'],
                                          **self.controller_params}, node=entry.node_name)

    @cached_property
    def _duration(self) -> float:
        d = self.scenario().duration if self.duration is None else float(self.duration)
        if not np.isfinite(d) or d <= 0.0 or d > 3600.0:
            raise ValueError(f'duration = {self.duration!r} is not allowed: expected a number of '
                             'seconds in (0, 3600]')
        return d

    def resolved_duration(self) -> float:
        """The run's duration [s]: given, or the preset's."""
        return self._duration

    def with_seed(self, seed: int) -> 'RunSpec':
        """The same run on road seed `seed`; the plant and controller values already
        resolved are shared (only the road changes)."""
        spec = replace(self, road_params={**self.road_params, 'seed': int(seed)})
        for name in ('plant_values', 'controller_values', '_duration'):
            if name in self.__dict__:
                spec.__dict__[name] = self.__dict__[name]
        return spec


def build(spec: RunSpec):
    """(road, plant, controller, duration, plant parameter values) for `spec`, from its
    resolved values (validated once, when first asked for)."""
    duration = spec.resolved_duration()
    plant_values = spec.plant_values
    dt = 1.0 / plant_values['rate_hz']
    road = road_from_values(spec.road_node_values, dt=dt)
    controller = registry.get(spec.controller).factory(spec.controller_values)
    plant = Plant(VehicleParams.from_parameters(plant_values), dt=dt)
    return road, plant, controller, duration, plant_values


def simulate(spec: RunSpec, recorder=None, should_stop=None) -> tuple[RunData | None, GraphStats]:
    """Run `spec` once; returns the in-memory `RunData` when no `recorder` is given."""
    road, plant, controller, duration, values = build(spec)
    buffer = RunBuffer() if recorder is None else None
    stats = run_graph(road, plant, controller, duration, recorder or buffer, should_stop,
                      command_timeout=values['command_timeout'])
    return (buffer.data() if buffer is not None else None), stats


def _batch_specs(controller, road, vehicles, seeds, duration, controller_params):
    n = len(vehicles)
    seeds = [None] * n if seeds is None else list(seeds)
    if len(seeds) != n:
        raise ValueError(f'seeds has {len(seeds)} entries: expected one per vehicle ({n})')
    return [RunSpec(controller, road, duration, dict(v),
                    {} if s is None else {'seed': int(s)}, dict(controller_params or {}))
            for v, s in zip(vehicles, seeds)]


def simulate_batch(controller: str, road: str, vehicles: Sequence[Mapping[str, Any]],
                   seeds: Sequence[int] | None = None, duration: float | None = None,
                   controller_params: Mapping[str, Any] | None = None) -> RunData:
    """Run N vehicles side by side and return their signals with a trailing batch axis.

    Each vehicle runs through the compiled graph loop in turn (the same
    numbers as `simulate` of its own spec); for metrics only, `simulate_metrics`
    keeps no per-step arrays.

    Parameters
    ----------
    vehicles : sequence of plant_node overrides, one per vehicle
    seeds : sequence of int, optional
        Road seed per vehicle (random road); the preset's seed when omitted.

    Returns
    -------
    RunData
        Arrays with a trailing batch axis of length N, e.g. ``heave_acc`` (n, N).
    """
    runs = [simulate(spec)[0] for spec in _batch_specs(controller, road, vehicles, seeds,
                                                         duration, controller_params)]
    return RunData(**{f.name: runs[0].t if f.name == 't' else
                      np.stack([getattr(r, f.name) for r in runs], axis=-1)
                      for f in fields(RunData)})


def simulate_metrics(controller: str, road: str, vehicles: Sequence[Mapping[str, Any]],
                     seeds: Sequence[int] | None = None, duration: float | None = None,
                     controller_params: Mapping[str, Any] | None = None) -> list[dict]:
    """Run N vehicles (each its own plant overrides and road seed); one metrics dict each.

    The sweep's workhorse: every vehicle runs through the compiled graph loop
    into a `MetricsAccumulator` (the SPEC section 7 metrics of its preset:
    steady state for the sine road, settling for the bump), so memory does not
    grow with N and no per-step arrays of the batch are kept.  Each dict also
    carries ``steps`` and ``nonfinite`` (None or where the run stopped).
    """
    from halfcar_bringup.metrics.compute import MetricsAccumulator

    out = []
    for spec in _batch_specs(controller, road, vehicles, seeds, duration, controller_params):
        r, plant, ctrl, dur, values = build(spec)
        scenario = spec.scenario()
        acc = MetricsAccumulator(plant.params, plant.dt, scenario.steady_state_from,
                                 bump=(scenario.road.get('profile') == 'bump'),
                                 samples=int(round(dur / plant.dt)))
        steps = int(round(dur / plant.dt))
        stats = run_graph(r, plant, ctrl, dur, acc, command_timeout=values['command_timeout'],
                          block_steps=min(max(steps, 1), 20_000))
        m = acc.result()
        m['steps'] = stats.steps
        m['nonfinite'] = stats.nonfinite
        out.append(m)
    return out
