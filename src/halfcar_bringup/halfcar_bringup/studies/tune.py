"""``halfcar tune``: a controller's parameters tuned on Optuna against a set of cases.

A study is: a controller, parameters with ranges (``NODE.PARAM=LOW:HIGH[:log]``, checked
against the ParamSpec tables), objectives (a metric and a reduction over the cases), the
cases (`case_specs` of a part), a sampler.  A trial's cases are runs of ``halfcar run``
(`RunSpec.from_sources`, then `run`) on the executor of ``halfcar sweep``.  The hard
limits are Optuna constraints, never penalties (`constraints`).  The study lives in an
Optuna journal file in the output directory (`tune_store`: why, and how a killed trial
is handled), so the same command resumes it and two workers can share it.
docs/tune.md has the rules and the measured results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from halfcar_controller import registry
from halfcar_controller.base import CONTROLLER_NODE_PARAMETERS
from halfcar_plant.parameters import (DOUBLE, DOUBLE_PAIR, INTEGER, PLANT_NODE_PARAMETERS,
                                      PLANT_PARAMETERS, ParameterError)
from road_profile.parameters import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS

from halfcar_bringup.run.presets import PRESETS, VEHICLE_GRID
from halfcar_bringup.run.runner import batches, run_batch
from halfcar_bringup.run.spec import RunSpec, Sources
from halfcar_bringup.studies.suite_cases import load_suite

PARTS = ('presets', 'grid', *PRESETS)
"""Named parts of the cases: the preset roads on the nominal car; the presets on the
paper's six-car mass grid; one preset road.  Besides these, ``suite`` (every case of the
benchmark suite) and ``suite:FAMILY`` (one family of it, `halfcar suite --list`)."""

REDUCTIONS = ('ratio', 'mean', 'max')
"""ratio: mean over cases of metric / the passive car's on the same case (default);
mean: mean over cases; max: the worst case."""

DEFAULT_OBJECTIVE = 'heave_acc_wk_rms_mps2'

CONSTRAINTS = (
    ('tyre_load', ('tyre_load_ratio_front', 'tyre_load_ratio_rear')),
    ('deflection', ('deflection_ratio_front', 'deflection_ratio_rear')),
    ('force', ('force_ratio',)),
)
"""Hard limits, each ``max over cases and corners of ratio - 1 <= 0`` (SPEC section 7)."""


class TuneError(ValueError):
    """A study that cannot be run as given (one line for the user)."""


def case_specs(part: str, controller: str, sources: Sources) -> list[tuple[str, RunSpec]]:
    """The cases of `part` for `controller` with `sources` (a trial's values last).

    The one place that says what the cases are: the presets (`PARTS`), or the benchmark
    suite's cases (``suite``, ``suite:FAMILY``), each named as in suite.csv.
    """
    if part == 'suite' or part.startswith('suite:'):
        family = part.partition(':')[2]
        cases = load_suite().select([family] if family else None)
        return [(c.name, c.spec(controller, sources)) for c in cases]
    if part not in PARTS:
        raise TuneError(f'--part {part!r} is not known: expected one of {", ".join(PARTS)}, '
                        'suite or suite:FAMILY')
    roads = list(PRESETS) if part in ('presets', 'grid') else [part]
    cars = list(enumerate(VEHICLE_GRID)) if part == 'grid' else [(None, {})]
    out = []
    for road in roads:
        for i, car in cars:
            extra = [{'plant_node': dict(car)}] if car else []
            name = road if i is None else f'{road}/car{i + 1}'
            out.append((name, RunSpec.from_sources(controller, road, None,
                                                   [*extra, *sources])))
    return out


# -- what is tuned -------------------------------------------------------------------------

@dataclass(frozen=True)
class Range:
    """One tuned parameter: ``NODE.PARAM`` in [low, high], log-uniform if `log`."""

    node: str
    param: str
    low: float
    high: float
    log: bool = False
    integer: bool = False

    @property
    def name(self) -> str:
        """``NODE.PARAM``."""
        return f'{self.node}.{self.param}'

    def text(self) -> str:
        """The range as given on the command line."""
        return f'{self.name}={self.low!r}:{self.high!r}' + (':log' if self.log else '')


def tables(controller: str) -> dict[str, tuple]:
    """Every node's ParamSpec table in a run of `controller`."""
    entry = registry.get(controller)
    return {'plant_node': PLANT_PARAMETERS + PLANT_NODE_PARAMETERS,
            'road_node': ROAD_PARAMETERS + ROAD_NODE_PARAMETERS,
            entry.node_name: entry.parameters + CONTROLLER_NODE_PARAMETERS}


def parse_range(text: str, controller: str) -> Range:
    """``NODE.PARAM=LOW:HIGH[:log]`` checked against the tables, or one `TuneError` line."""
    key, sep, rest = text.partition('=')
    node, dot, param = key.strip().partition('.')
    parts = rest.split(':')
    form = (f'--param {text!r}: expected NODE.PARAM=LOW:HIGH[:log], e.g. '
            f'{registry.get(controller).node_name}.kp=1:100:log')
    if not sep or not dot or len(parts) not in (2, 3) or (len(parts) == 3
                                                         and parts[2] != 'log'):
        raise TuneError(form)
    try:
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise TuneError(form) from None
    known = tables(controller)
    if node not in known:
        raise TuneError(f'--param {key}: node {node!r} is not in a {controller} run: expected '
                        f'one of {", ".join(known)}')
    spec = next((s for s in known[node] if s.name == param), None)
    if spec is None:
        raise TuneError(f'--param {key}: {node} has no parameter {param!r}: expected one of '
                        f'{", ".join(s.name for s in known[node])}')
    if spec.kind not in (DOUBLE, DOUBLE_PAIR, INTEGER) or param in ('rate_hz', 'duration'):
        raise TuneError(f'--param {key}: not a tunable number ({spec.kind}): expected a '
                        'gain, mass or other number of the run')
    lo = -math.inf if spec.low is None else spec.low
    hi = math.inf if spec.high is None else spec.high
    log = len(parts) == 3
    if not (math.isfinite(low) and math.isfinite(high) and lo <= low < high <= hi) or (
            log and low <= 0.0):
        raise TuneError(f'--param {key}={rest}: expected {lo:g} <= LOW < HIGH <= {hi:g} '
                        f'(the range of {key})' + (', LOW > 0 for :log' if log else ''))
    return Range(node, param, low, high, log, spec.kind == INTEGER)


@dataclass(frozen=True)
class Objective:
    """A metric of every case, reduced to one number to minimise."""

    metric: str
    reduction: str = 'ratio'

    @property
    def name(self) -> str:
        """``metric:reduction``."""
        return f'{self.metric}:{self.reduction}'

    def value(self, metrics: Sequence[Mapping], passive: Sequence[Mapping]) -> float:
        """The objective of a trial's case metrics (`passive`: the same cases, passive car)."""
        v = np.array([m[self.metric] for m in metrics], dtype=float)
        if self.reduction == 'ratio':
            return float(np.mean(v / np.array([p[self.metric] for p in passive], dtype=float)))
        return float(np.mean(v) if self.reduction == 'mean' else np.max(v))


def parse_objective(text: str, metric_names: Sequence[str]) -> Objective:
    """``METRIC[:REDUCTION]``, the metric one of `metric_names`."""
    metric, _, reduction = text.partition(':')
    reduction = reduction or 'ratio'
    if metric not in metric_names:
        raise TuneError(f'--objective {text!r}: {metric!r} is not a metric: expected one of '
                        f'{", ".join(metric_names)}')
    if reduction not in REDUCTIONS:
        raise TuneError(f'--objective {text!r}: reduction {reduction!r}: expected one of '
                        f'{", ".join(REDUCTIONS)}')
    return Objective(metric, reduction)


def constraints(metrics: Sequence[Mapping]) -> list[float]:
    """``[tyre, deflection, force]``, each max over cases of ratio - 1 (feasible: all <= 0)."""
    return [max(float(m[k]) for m in metrics for k in keys) - 1.0 for _, keys in CONSTRAINTS]


# -- the study -------------------------------------------------------------------------------

@dataclass(frozen=True)
class TuneStudy:
    """What one ``halfcar tune`` command asks, validated by `validate`."""

    controller: str
    ranges: tuple[Range, ...]
    objectives: tuple[Objective, ...]
    part: str = 'presets'
    sampler: str = 'auto'
    seed: int = 1
    base: Sources = field(default=())
    """--params / --set, under every trial's values"""

    def sources(self, values: Mapping[str, Any]) -> list:
        """The base sources and a trial's `values` (``{NODE.PARAM: value}``) last."""
        per_node: dict[str, dict[str, Any]] = {}
        for name, v in values.items():
            node, param = name.split('.', 1)
            per_node.setdefault(node, {})[param] = v
        return [*self.base, per_node]

    def specs(self, values: Mapping[str, Any]) -> list[tuple[str, RunSpec]]:
        """The cases of a trial with `values`."""
        return case_specs(self.part, self.controller, self.sources(values))

    def defaults(self) -> dict[str, Any]:
        """The tuned parameters' values in the default run (base sources included)."""
        spec = case_specs(self.part, self.controller, list(self.base))[0][1]
        out = {}
        for r in self.ranges:
            v = spec.nodes[r.node][r.param]
            out[r.name] = float(v[0]) if isinstance(v, tuple) else v
        return out

    def identity(self) -> dict[str, Any]:
        """Every input that changes a trial (``study.json``); the trial budget is not one."""
        settings = {f'{n}.{p}': repr(v) for s in self.base for n, ps in s.items()
                    for p, v in ps.items()}
        return {'halfcar_tune': 1, 'controller': self.controller, 'part': self.part,
                'params': [r.text() for r in self.ranges],
                'objectives': [o.name for o in self.objectives], 'sampler': self.sampler,
                'seed': self.seed, '--params/--set': settings}

    def validate(self) -> None:
        """Refuse a bad study before anything runs: both ends of every range must build."""
        if not self.ranges:
            raise TuneError('--param: expected at least one NODE.PARAM=LOW:HIGH[:log]')
        if len({r.name for r in self.ranges}) != len(self.ranges):
            raise TuneError('--param names a parameter twice: expected each once')
        if self.sampler == 'cmaes' and len(self.objectives) > 1:
            raise TuneError('--sampler cmaes takes one objective: use nsga2 (the default for '
                            'several)')
        for end in ('low', 'high'):
            values = {r.name: getattr(r, end) for r in self.ranges}
            try:
                self.specs(values)
            except ParameterError as err:
                raise TuneError(f'--param at the {end} ends: {err}') from None


def run_cases(items: Sequence[tuple[str, RunSpec]]) -> list[tuple[str, str | None, dict]]:
    """``(case, failure or None, metrics)`` of each ``(case, spec)``, the cars in one batch (an
    executor task): each case's metrics are those of its run alone (`runner.run_batch`)."""
    results = run_batch([spec for _, spec in items])
    return [(name, r.failure, r.metrics) for (name, _), r in zip(items, results)]


def evaluate(specs: Sequence[tuple[str, RunSpec]], executor,
             should_stop: Callable[[], bool] | None = None):
    """Every case's metrics in case order, or ``(None, why)`` if one failed or a stop came.

    The cases go out as batches, about two per worker thread so that long and short cases
    even out; a stop is seen between batches, as it was between cases."""
    size = max(1, math.ceil(len(specs) / (2 * executor.workers)))
    got: dict[str, dict] = {}
    tasks = batches(specs, size, key=lambda item: item[1].controller)
    for _, rows in executor.map_unordered(run_cases, tasks, should_stop):
        for name, failure, metrics in rows:
            if failure:
                return None, f'{name}: {failure}'
            got[name] = metrics
    if len(got) < len(specs):
        return None, 'stopped'
    return [got[name] for name, _ in specs], None
