"""``halfcar sweep``: a robustness study over a parameter grid.

A study is the Cartesian product of gridded parameters x road seeds x
controllers on one road preset. Every point is validated through the same
builder as ``halfcar run`` (`RunSpec.from_sources`) before anything runs;
points are grouped into tasks that an executor runs (threads of this
process, or an existing Dask cluster with ``--scheduler``: `run.executors`);
each finished task's rows are appended to ``results.csv`` at once, so an
interrupted study keeps what it finished and
``--resume`` runs only the rest. When the study completes the file is
rewritten in study order, so a resumed study and a clean one give the same
file.
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from halfcar_controller import registry
from halfcar_plant.parameters import ParameterError, parse_value

from halfcar_bringup.run.executors import ExecutorLost, LocalExecutor, open_executor
from halfcar_bringup.run.graph import CALL_VEHICLES
from halfcar_bringup.run.presets import PRESETS
from halfcar_bringup.run.runner import Sinks, run_batch
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies.study_dir import (IDENTITY_VERSION, RESULTS, ResultsFile, StudyLock,
                                               check_identity)

KEY_COLUMNS = ('controller', 'road', 'seed')
STATUS_OK = 'ok'


class SweepError(ValueError):
    """A study that cannot be run as given (one line for the user)."""


class SweepStopped(Exception):
    """A signal ended the study; `finished` rows of it are in results.csv (0: no file)."""

    def __init__(self, finished: int, total: int):
        super().__init__(f'{finished} of {total} runs finished')
        self.finished, self.total = finished, total


class SweepLost(RuntimeError):
    """The cluster went away mid-study (`reason`); `finished` rows are in results.csv."""

    def __init__(self, reason: str, finished: int, total: int):
        super().__init__(reason)
        self.reason, self.finished, self.total = reason, finished, total


# -- the study ---------------------------------------------------------------------------------

def parse_grid(items: Iterable[str]) -> dict[str, tuple[Any, ...]]:
    """``NODE.PARAM=V1,V2,...`` items as ``{'NODE.PARAM': (V1, V2, ...)}``.

    Values are parsed as YAML scalars; commas inside brackets belong to the value,
    so ``plant_node.unsprung_mass=[27,30],33`` gives a pair and a scalar.
    """
    grid: dict[str, tuple[Any, ...]] = {}
    for item in items:
        key, sep, text = item.partition('=')
        node, dot, param = key.strip().partition('.')
        if not sep or not dot or not node or not param:
            raise SweepError(f'--grid {item!r}: expected NODE.PARAM=V1,V2,..., '
                             'e.g. plant_node.sprung_mass=450,500,550')
        values = [parse_value(v) for v in _split_values(text)]
        if not values or any(v is None for v in values):
            raise SweepError(f'--grid {item!r}: expected one or more comma-separated values')
        name = f'{node}.{param}'
        if name in grid:
            raise SweepError(f'--grid {name} is given twice: give all its values in one --grid')
        grid[name] = tuple(values)
    return grid


def _split_values(text: str) -> list[str]:
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == '[') - (ch == ']')
        if ch == ',' and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts if p.strip()]


def parse_seeds(text: str) -> range:
    """``A:B`` (both included) or a single ``N`` as a range of seeds (a million seeds as a
    tuple would be 36 MB, pickled into every task sent to a cluster)."""
    try:
        if ':' in text:
            a, b = (int(v) for v in text.split(':', 1))
        else:
            a = b = int(text)
    except ValueError:
        raise SweepError(f'--seeds {text!r}: expected A:B (both included) or N, '
                         'whole numbers, e.g. 1:50') from None
    if a < 0 or b < a or b - a >= 1_000_000:
        raise SweepError(f'--seeds {text!r}: expected 0 <= A <= B, at most 1000000 seeds')
    return range(a, b + 1)


@dataclass(frozen=True)
class Point:
    """One run of a study: a controller, a seed and one value per gridded parameter."""

    controller: str
    road: str
    seed: int
    values: tuple[tuple[str, Any], ...]
    """(``NODE.PARAM``, value) in the order of the study's grid"""

    def key(self) -> tuple[str, ...]:
        """What identifies the point in results.csv (its key columns as text)."""
        return (self.controller, self.road, str(self.seed),
                *(format_value(v) for _, v in self.values))

    def sources(self) -> list[dict[str, dict[str, Any]]]:
        """Per-node overrides of this point (the ``--set`` form), seed included."""
        per_node: dict[str, dict[str, Any]] = {'road_node': {'seed': self.seed}}
        for name, value in self.values:
            node, param = name.split('.', 1)
            per_node.setdefault(node, {})[param] = value
        return [per_node]


def format_value(v: Any) -> str:
    """A grid value as written in results.csv (a pair as ``[a, b]``)."""
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(format_value(x) for x in v) + ']'
    return repr(float(v)) if isinstance(v, float) else str(v)


@dataclass(frozen=True)
class Study:
    """A robustness study: what to run, validated once by `validate`."""

    controllers: tuple[str, ...]
    road: str
    grid: Mapping[str, tuple[Any, ...]]
    seeds: Sequence[int]
    duration: float | None = None
    base: Sequence[Mapping[str, Mapping[str, Any]]] = field(default=())
    """per-node overrides common to every point (``--params`` / ``--set``)"""

    @property
    def columns(self) -> tuple[str, ...]:
        """Key columns of results.csv."""
        return (*KEY_COLUMNS, *self.grid)

    def points(self, seeds: Sequence[int] | None = None) -> Iterator[Point]:
        """Every point, in study order: controller, then grid (last varies fastest), then seed
        (`seeds`, default the study's)."""
        names = list(self.grid)
        for c in self.controllers:
            for combo in itertools.product(*(self.grid[n] for n in names)):
                for s in self.seeds if seeds is None else seeds:
                    yield Point(c, self.road, s, tuple(zip(names, combo)))

    def __len__(self) -> int:
        return len(self.controllers) * math.prod(len(v) for v in self.grid.values()) * len(
            self.seeds)

    def identity(self) -> dict[str, Any]:
        """Every input that changes a row of results.csv, as JSON (``study.json``)."""
        settings: dict[str, str] = {}
        for source in self.base:
            for node, params in source.items():
                for param, value in params.items():
                    settings[f'{node}.{param}'] = format_value(value)
        return {'halfcar_study': IDENTITY_VERSION, 'controllers': list(self.controllers),
                'road': self.road,
                'grid': {n: [format_value(v) for v in vs] for n, vs in self.grid.items()},
                'seeds': f'{self.seeds[0]}:{self.seeds[-1]}' if self.seeds else '',
                'duration': None if self.duration is None else repr(float(self.duration)),
                '--params/--set': settings}

    def spec(self, point: Point) -> RunSpec:
        """The run of `point`, through the builder of ``halfcar run``."""
        return RunSpec.from_sources(point.controller, point.road, self.duration,
                                    [*self.base, *point.sources()])

    def group_spec(self, point: Point) -> RunSpec:
        """`spec` of `point`'s controller and grid values, built once per study object (on
        the seed of the first such point asked for): the runs take their seed with
        ``with_seed`` (the seeds only change the road), so a task does not build again
        what `validate` or an earlier task built."""
        cache = self.__dict__.setdefault('_group_specs', {})   # not a field: frozen, no eq
        key = (point.controller, point.key()[3:])   # the values as text: a pair (a list) too
        spec = cache.get(key)
        if spec is None:
            spec = cache[key] = self.spec(point)
        return spec

    def validate(self) -> None:
        """Refuse a bad study before anything runs: names, ranges, combinations.

        Every (controller, grid combination) is built once, with the first seed; the
        seeds only change the road, so the last is checked as the tasks take it
        (`RunSpec.with_seed`, against road_node's table), not built again.
        """
        if not self.controllers:
            raise SweepError('--controllers: expected at least one controller')
        for c in self.controllers:
            registry.get(c)
        if len(set(self.controllers)) != len(self.controllers):
            raise SweepError('--controllers: each controller once')
        if self.road not in PRESETS:
            raise SweepError(f'--road {self.road!r} is not known: expected one of '
                             f'{", ".join(PRESETS)}')
        for name in self.grid:
            if name.split('.', 1)[1] == 'seed':
                raise SweepError(f'--grid {name}: give road seeds with --seeds')
            if name.split('.', 1)[0] != 'plant_node' and name.split('.', 1)[0] != 'road_node' \
                    and not name.split('.', 1)[0].endswith('_node'):
                raise SweepError(f'--grid {name}: expected NODE.PARAM with NODE one of '
                                 'plant_node, road_node or a controller node')
        if len(self) == 0:
            raise SweepError('the study has no runs')
        for p in self.points(sorted({self.seeds[0], self.seeds[-1]})):
            try:
                spec = self.group_spec(p)
                if p.seed != spec.road_values['seed']:
                    spec.with_seed(p.seed)
            except ParameterError as err:
                raise SweepError(f'{p.controller}, {_describe(p.values)}: {err}') from None


def _describe(values) -> str:
    return ', '.join(f'{n}={format_value(v)}' for n, v in values) or 'no grid'


# -- running points ----------------------------------------------------------------------------

def run_points(study: Study, points: Sequence[Point], bags: str | None = None,
               should_stop: Callable[[], bool] | None = None) -> list[dict]:
    """Run `points` (one task, one batch: `run_batch`) and return one results row per point.

    Points that differ only in their seed share one validated run description.
    A run that fails, goes non-finite or breaks a limit is a row with its
    status, never an exception: a study does not stop for one vehicle (a batch
    that raises is run again one point at a time, so the row says which).
    `should_stop()` (threads of this process only: it does not pickle) ends the
    task at the next compiled call: the runs it cut short have no row.
    """
    rows: list[dict | None] = []
    todo: list[tuple[int, RunSpec, Sinks]] = []
    for p in points:
        row: dict[str, Any] = dict(zip(study.columns, p.key()))
        rows.append(row)
        try:
            bag = None if bags is None else Path(bags) / _bag_name(p)
            todo.append((len(rows) - 1, study.group_spec(p).with_seed(p.seed), Sinks(bag=bag)))
        except Exception as err:   # noqa: BLE001 - the row carries the reason
            row['status'] = failed(err)
    results = batch_results([t[1] for t in todo], [t[2] for t in todo], should_stop)
    for (i, _, _), result in zip(todo, results):
        if isinstance(result, Exception):
            rows[i]['status'] = failed(result)
        elif result.stats.interrupted:
            rows[i] = None
        else:
            rows[i]['status'] = status_of(result.metrics, result.stats.nonfinite)
            rows[i].update(result.metrics)
    if any(r is None for r in rows):   # stopped: the rows before the first cut run stand
        rows = rows[:rows.index(None)]
    return [r for r in rows if r is not None]


def batch_results(specs: Sequence[RunSpec], sinks: Sequence[Sinks],
                  should_stop: Callable[[], bool] | None = None) -> list:
    """`run_batch` of `specs`; if the batch raises, each spec alone, so that each gets its
    `RunResult` or the exception that is its row's reason."""
    try:
        return run_batch(specs, sinks, should_stop)
    except Exception:   # noqa: BLE001 - one point of the batch: find which, row by row
        results = []
        for spec, s in zip(specs, sinks):
            try:
                results.append(run_batch([spec], [s], should_stop)[0])
            except Exception as err:   # noqa: BLE001 - the row carries the reason
                results.append(err)
        return results


def failed(err: Exception) -> str:
    """A row's status for a run that raised `err` (one line, at most 200 characters)."""
    return 'failed: ' + ' '.join(str(err).split())[:200]


def _bag_name(p: Point) -> str:
    parts = [p.controller, p.road, f'seed{p.seed}']
    parts += [f'{n.split(".", 1)[1]}{format_value(v)}' for n, v in p.values]
    return '_'.join(parts).replace(' ', '').replace('[', '').replace(']', '').replace(',', '-')


LIMIT_KEYS = {
    'deflection_ratio_front': 'deflection_front', 'deflection_ratio_rear': 'deflection_rear',
    'tyre_load_ratio_front': 'tyre_lift_front', 'tyre_load_ratio_rear': 'tyre_lift_rear',
}
"""Metrics whose value above 1 breaks a limit of SPEC section 7 (travel; tyre lift-off)."""

LIFTOFF_KEYS = {'tyre_load_ratio_front': 'tyre_liftoff_share_front',
                'tyre_load_ratio_rear': 'tyre_liftoff_share_rear'}
"""The exact lift-off test where the metrics have it: a share of steps > 0 with the dynamic
load below minus the static one.  A peak |dynamic load| above the static one may also be a
compression, which keeps the wheel on the road (docs/metrics.md)."""


def _broken(metrics: Mapping[str, Any], key: str) -> bool:
    exact = LIFTOFF_KEYS.get(key)
    if exact is not None and exact in metrics:
        return metrics[exact] > 0.0
    return metrics.get(key, 0.0) > 1.0


def status_of(metrics: Mapping[str, Any], nonfinite: str | None = None) -> str:
    """``ok``, ``nonfinite: ...`` or ``limit: deflection_front tyre_lift_rear ...``.

    A settling time may be NaN (the body never settled), and so may a spectral peak (a
    record shorter than the band's lowest frequency has no bin in it), a crest factor
    (a signal that is zero throughout) and the energy per km (no road speed): those are
    values ("undefined"), not a blow-up.
    """
    if nonfinite:
        return 'nonfinite: ' + nonfinite
    bad = [k for k, v in metrics.items() if isinstance(v, float) and not math.isfinite(v)
           and not k.endswith(('settling_time_s', '_crest_factor', 'energy_per_km_jpkm'))
           and '_fft_peak_' not in k]
    if bad:
        return 'nonfinite: ' + bad[0]
    broken = [name for key, name in LIMIT_KEYS.items() if _broken(metrics, key)]
    return 'limit: ' + ' '.join(broken) if broken else STATUS_OK


def chunks(points: Iterable[Point], size: int) -> Iterator[list[Point]]:
    """`points` in consecutive tasks of `size` (the last may be shorter), as they are drawn."""
    it = iter(points)
    while batch := list(itertools.islice(it, size)):
        yield batch


def task_size(n_points: int, workers: int) -> int:
    """Points per task: about 24 tasks per worker thread and at most 32 points (under a
    second of 10 s runs), so a lost worker costs little and the last tasks leave no thread
    idle for long (a task costs the scheduler about a millisecond, and this process a results
    append and an fsync: issue 9's sweep in tasks of 32 took 0.95 of the CPU of tasks of 16,
    its wall time within the noise, 8 alternating pairs, 2026-12-22); more than one, a whole
    number of the batched loop's calls (`graph.CALL_VEHICLES`: 13 points ran as a call of 8
    and one of 5, the 5 at the scalar remainder's speed)."""
    size = max(1, math.ceil(n_points / (24 * max(1, workers))))
    return 1 if size == 1 else min(32, CALL_VEHICLES * math.ceil(size / CALL_VEHICLES))


# -- running the study ---------------------------------------------------------------------

def run_study(study: Study, out: Path, workers: int = 0, scheduler: str | None = None,
              resume: bool = False, bags: bool = False,
              progress: Callable[[int, int], None] | None = None,
              should_stop: Callable[[], bool] | None = None,
              batch: int | None = None, runner: Callable | None = None,
              results_name: str = RESULTS, what: str = 'sweep') -> ResultsFile:
    """Run every point of `study` not yet in ``out/results.csv``; returns the results.

    `runner(study, points, bags=, should_stop=) -> rows` runs one task (default
    `run_points`); the suite passes its own, with its file name (`results_name`) and its
    name for the lock (`what`).

    The executor comes first (a scheduler that cannot be had leaves no `out`); then
    `out` is locked for the whole study and its ``study.json`` checked (``--resume``)
    or written. Points are drawn as workers free up: nothing is listed up front. A task is
    one batch (`run_points`) of `batch` points (default `task_size`).

    Raises
    ------
    SweepStopped
        When `should_stop()` turned true (the finished rows are on disk).
    SweepLost
        When the scheduler went away (the finished rows are on disk).
    """
    stopped = should_stop or (lambda: False)
    total = len(study)
    with open_executor(workers or (os.cpu_count() or 1), scheduler) as executor, \
            StudyLock(out, what):
        results = ResultsFile(out / results_name, study.columns)
        check_identity(out, study.identity(), resume, results.path.exists())
        if resume:
            results.load()
        done = len(results.done)
        todo = (p for p in study.points() if p.key() not in results.done)
        bag_dir = str(out / 'bags') if bags else None
        local = isinstance(executor, LocalExecutor)
        task = partial(runner or run_points, study, bags=bag_dir,
                       should_stop=should_stop if local else None)
        if progress:
            progress(done, total)
        size = batch or task_size(total - done, executor.workers)
        try:
            for _, rows in executor.map_unordered(task, chunks(todo, size), stopped):
                if rows:
                    results.append(rows)
                done += len(rows)
                if progress:
                    progress(done, total)
        except ExecutorLost as err:
            raise SweepLost(str(err), len(results.done), total) from None
        if stopped() or len(results.done) < total:
            raise SweepStopped(len(results.done), total)
        results.rewrite_in_order(p.key() for p in study.points())
    return results
