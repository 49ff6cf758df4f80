"""`run(spec, sinks) -> RunResult` and `run_batch(specs, sinks) -> [RunResult]`: the one way a
simulation happens (`run` is the batch of one).

Every caller (``halfcar run``, compare and its ablation, replay, sweep, the
report, the live view, tests and benchmarks) builds a `RunSpec`, says which
sinks it wants (`Sinks`: a bag, the in-memory data, the live view, a
progress line) and gets a `RunResult`.  The metrics always come from a
`MetricsAccumulator` fed by the run itself: nothing reads back a bag it has
just written.  This module is the only caller of the graph loop
(`graph.run_graphs`).  A batch runs its vehicles of one controller kind in
one compiled loop (docs/kernels.md, "The batched loop"); each vehicle gets the
samples, metrics and bag of its run alone.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

from halfcar_bags.target import check_target
from halfcar_bags.writer import BagRecorder
from halfcar_plant.rundata import RunBuffer, RunData

from halfcar_bringup.metrics.accumulator import MetricsAccumulator, fft_peaks_of
from halfcar_bringup.report.foxglove import write_layout
from halfcar_bringup.run.executors import LocalExecutor
from halfcar_bringup.run.graph import BLOCK_STEPS, GraphStats, Lane, as_sinks, run_graphs
from halfcar_bringup.run.outcome import run_failure
from halfcar_bringup.run.progress import RunProgress
from halfcar_bringup.run.spec import RunSpec

T = TypeVar('T')

STUDY_BLOCK_STEPS = 10_000
"""Steps per block of a run that feeds no bag, live view or buffer: fewer trips through Python
(the metrics are the same for any block size)."""


@dataclass(frozen=True)
class Sinks:
    """What a run feeds besides its metrics."""

    bag: Path | None = None
    """record a bag here (refused if it exists, unless `force`); None: no bag"""
    force: bool = False
    """replace an existing bag at `bag` (only once the new one is complete)"""
    keep_data: bool = False
    """keep every sample in memory (`RunResult.data`): figures, tests"""
    live: Any = None
    """a started `report.live.LiveView` that serves the run"""
    progress: bool = False
    """a progress bar or line on stderr"""
    extra: tuple = ()
    """further objects with ``write_block(block)`` (or the per-step ``record``)"""


@dataclass
class RunResult:
    """What one run gives: its metrics, what happened, where its bag is, its data if kept."""

    spec: RunSpec
    metrics: dict[str, Any]
    stats: GraphStats
    bag: Path | None = None
    data: RunData | None = field(default=None, repr=False)

    @property
    def failure(self) -> str | None:
        """One line saying why the run failed (went non-finite), or None."""
        return run_failure(self.stats, self.metrics)


def run(spec: RunSpec, sinks: Sinks = Sinks(),
        should_stop: Callable[[], bool] | None = None) -> RunResult:
    """Run `spec` into `sinks`; `should_stop()`, polled every block, ends it early and cleanly.

    The batch of one (`run_batch`).  An existing bag at ``sinks.bag`` is refused
    unless ``sinks.force``, before anything runs; the bag gets its Foxglove
    layout beside it.

    Raises
    ------
    ValueError
        When the run recorded no sample at all and was not stopped (a state or output not
        finite at its first step); a run stopped before its first step is a result, marked
        interrupted, with no samples.
    """
    result = run_batch([spec], [sinks], should_stop)[0]
    if result.stats.steps == 0 and not result.stats.interrupted:
        raise ValueError('the run recorded no samples')
    return result


class _Vehicle:
    """One spec of a batch, built: its cores, accumulator, buffer, progress bar and sinks."""

    def __init__(self, spec: RunSpec, sinks: Sinks):
        self.spec, self.sinks = spec, sinks
        road, plant, controller = spec.build()
        self.plant = plant
        self.acc = MetricsAccumulator(plant.params, plant.dt, spec.window.steady_state_from,
                                      bump=spec.window.bump, samples=spec.steps,
                                      speed=spec.speed)
        self.buffer = RunBuffer() if sinks.keep_data else None
        self.bar = None
        if sinks.progress:
            self.bar = RunProgress(spec.duration, sinks.bag.name if sinks.bag is not None
                                   else spec.controller)
        self.plain = sinks.bag is None and sinks.live is None and self.buffer is None
        self.lane = Lane(road, plant, controller, spec.steps, [], spec.command_timeout)

    def open(self, stack: contextlib.ExitStack) -> None:
        """Start the bag (if any) inside `stack` and wire the sinks."""
        recorder = None
        if self.sinks.bag is not None:
            recorder = stack.enter_context(BagRecorder(
                self.sinks.bag, custom_data=self.spec.bag_metadata(), force=self.sinks.force))
        if self.bar is not None:
            stack.callback(self.bar.close)
        self.lane.sinks = as_sinks([recorder, self.acc, self.sinks.live, self.buffer, self.bar,
                                    *self.sinks.extra])

    def result(self) -> RunResult:
        if self.sinks.bag is not None:
            write_layout(self.sinks.bag, vehicle=self.plant.params)
        design = getattr(self.lane.controller, 'design_metrics', None)   # what a design
        metrics = {**self.acc.result(), **(design() if design is not None else {})}  # (H-inf)
        return RunResult(self.spec, metrics, self.lane.stats, self.sinks.bag,
                         self.buffer.data() if self.buffer is not None else None)


def run_batch(specs: Sequence[RunSpec], sinks: Sequence[Sinks] | None = None,
              should_stop: Callable[[], bool] | None = None) -> list[RunResult]:
    """Run every spec, vehicles of one controller kind (and dt) in one compiled loop.

    `sinks` holds one `Sinks` per spec (default: metrics only); every bag is
    checked before anything runs.  `should_stop()`, polled before every
    compiled call (at most `graph.CALL_VEHICLE_STEPS` vehicle-steps), ends the
    batch early: the unfinished runs are marked interrupted.  A run that
    recorded nothing (stopped before its first step) has empty metrics (nan)
    and ``stats.steps == 0``.  Each run's samples, metrics and bag are those of
    the same spec run alone (docs/kernels.md, "The batched loop").
    """
    specs = list(specs)
    sinks = [Sinks()] * len(specs) if sinks is None else list(sinks)
    if len(sinks) != len(specs):
        raise ValueError(f'run_batch: {len(sinks)} Sinks for {len(specs)} specs: expected one '
                         'per spec')
    for s in sinks:
        if s.bag is not None:
            check_target(s.bag, s.force)
    vehicles = [_Vehicle(spec, s) for spec, s in zip(specs, sinks)]
    block_steps = (STUDY_BLOCK_STEPS if all(v.plain for v in vehicles) else BLOCK_STEPS)
    with contextlib.ExitStack() as stack:
        for v in vehicles:
            v.open(stack)
        run_graphs([v.lane for v in vehicles], should_stop, block_steps)
    fft_peaks_of([v.acc for v in vehicles])
    return [v.result() for v in vehicles]


def batches(items: Iterable[T], size: int,
            key: Callable[[T], Any] = lambda spec: spec.controller) -> Iterator[list[T]]:
    """`items` (specs, or what `key` maps to a controller) as batches of at most `size`, each
    of one `key`: what an executor hands out (a suite, a tuner; a sweep's points already come
    grouped by controller). Order is kept within a key; items are drawn as batches are."""
    if size < 1:
        raise ValueError(f'batch size {size!r}: expected an integer >= 1')
    open_: dict[Any, list[T]] = {}
    for item in items:
        batch = open_.setdefault(key(item), [])
        batch.append(item)
        if len(batch) == size:
            yield open_.pop(key(item))
    yield from (b for b in open_.values() if b)


def run_batches(executor, specs: Iterable[RunSpec], size: int,
                should_stop: Callable[[], bool] | None = None
                ) -> Iterator[tuple[list[RunSpec], list[RunResult]]]:
    """``(batch, its results)`` as each batch of `specs` (`batches`: one controller, at most
    `size`) finishes on `executor` (`run.executors`), metrics only.

    On a `LocalExecutor` the running batches see `should_stop` too (it does not pickle: a
    Dask task is stopped by cancelling it); no batch starts once it is true.
    """
    local = isinstance(executor, LocalExecutor)
    task = partial(run_batch, sinks=None, should_stop=should_stop if local else None)
    yield from executor.map_unordered(task, batches(specs, size), should_stop)
