"""`run(spec, sinks) -> RunResult`: the one way a simulation happens.

Every caller (``halfcar run``, compare and its ablation, replay, sweep, the
report, the live view, tests and benchmarks) builds a `RunSpec`, says which
sinks it wants (`Sinks`: a bag, the in-memory data, the live view, a
progress line) and gets a `RunResult`.  The metrics always come from a
`MetricsAccumulator` fed by the run itself: nothing reads back a bag it has
just written.  This module is the only caller of the graph loop
(`graph.run_graph`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from halfcar_bags.target import check_target
from halfcar_bags.writer import BagRecorder
from halfcar_plant.rundata import RunBuffer, RunData

from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_bringup.report.foxglove import write_layout
from halfcar_bringup.run.graph import BLOCK_STEPS, GraphStats, run_graph
from halfcar_bringup.run.outcome import run_failure
from halfcar_bringup.run.progress import RunProgress
from halfcar_bringup.run.spec import RunSpec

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

    An existing bag at ``sinks.bag`` is refused unless ``sinks.force``, before
    anything runs; the bag gets its Foxglove layout beside it.

    Raises
    ------
    ValueError
        When the run recorded no sample at all (stopped before its first step).
    """
    road, plant, controller = spec.build()
    acc = MetricsAccumulator(plant.params, plant.dt, spec.window.steady_state_from,
                             bump=spec.window.bump, samples=spec.steps)
    buffer = RunBuffer() if sinks.keep_data else None
    bar = None
    if sinks.progress:
        bar = RunProgress(spec.duration, sinks.bag.name if sinks.bag is not None
                          else spec.controller)
    plain = sinks.bag is None and sinks.live is None and buffer is None
    block_steps = STUDY_BLOCK_STEPS if plain else BLOCK_STEPS

    def loop(recorder):
        try:
            return run_graph(road, plant, controller, spec.duration,
                             [recorder, acc, sinks.live, buffer, bar, *sinks.extra],
                             should_stop, command_timeout=spec.command_timeout,
                             block_steps=block_steps)
        finally:
            if bar is not None:
                bar.close()

    if sinks.bag is None:
        stats = loop(None)
    else:
        check_target(sinks.bag, sinks.force)
        with BagRecorder(sinks.bag, custom_data=spec.bag_metadata(),
                         force=sinks.force) as recorder:
            stats = loop(recorder)
        write_layout(sinks.bag, vehicle=plant.params)
    if stats.steps == 0:
        raise ValueError('the run recorded no samples')
    design = getattr(controller, 'design_metrics', None)   # what a design achieved (H-inf)
    metrics = {**acc.result(), **(design() if design is not None else {})}
    return RunResult(spec, metrics, stats, sinks.bag,
                     buffer.data() if buffer is not None else None)
