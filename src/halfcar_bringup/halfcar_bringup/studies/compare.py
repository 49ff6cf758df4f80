"""``halfcar compare``: every controller on every road, with tables, figures and the ablation.

The runs (and, for the full comparison, the ablation's) go to one executor
(`run.executors.LocalExecutor`: threads of this process, as a sweep's);
each comparison run records its bag and keeps its samples in memory for the
figures, so no bag is read back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from halfcar_plant.model import VehicleParams

from halfcar_bringup.report.figures import road_figures
from halfcar_bringup.report.html import Table, comparison_report
from halfcar_bringup.run.executors import LocalExecutor
from halfcar_bringup.run.progress import Counter
from halfcar_bringup.run.runner import RunResult, Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies.ablation import (ABLATION_CAPTION, ablation_markdown, ablation_rows,
                                              ablation_specs)
from halfcar_bringup.studies.tables import markdown, write_csv

FULL = ({'sine', 'bump', 'random'}, {'mfaflc', 'ipid'})
"""Roads and controllers a comparison must hold for its ablation to run beside it."""


class StudyStopped(Exception):
    """A signal ended the study; the finished runs' bags are complete, nothing else is written."""


class StudyFailed(RuntimeError):
    """Some runs failed (one line saying which and why); the others' tables are written."""


def bag_of(out: Path, spec: RunSpec) -> Path:
    """Where compare records `spec`'s bag."""
    return out / f'{spec.controller}_{spec.road}'


def _task(out: Path, force: bool, should_stop: Callable[[], bool]):
    """The executor's task: ``(key, spec, bag?)`` -> ``(RunResult | None, error line | None)``."""
    def one(task) -> tuple[RunResult | None, str | None]:
        _, spec, record = task
        if should_stop():
            return None, None
        sinks = Sinks(bag=bag_of(out, spec), force=force, keep_data=True) if record else Sinks()
        try:
            return run(spec, sinks, should_stop), None
        except Exception as err:  # noqa: BLE001 - reported as one line, the others go on
            return None, f'{type(err).__name__}: {" ".join(str(err).split())[:300]}'
    return one


def run_comparison(specs: Sequence[RunSpec], out: Path, jobs: int = 2, should_stop=None,
                   figures: bool = True, force: bool = False, command: str = '',
                   progress=None) -> Path:
    """Run `specs` on `jobs` threads; write bags, metrics.md, metrics.csv, figures and
    report.html to `out`. `progress(done, total, note)` hears of each finished run.

    Raises
    ------
    StudyStopped
        When `should_stop` turned true: no tables or figures are written.
    StudyFailed
        After writing the tables of the runs that succeeded, when some failed.
    """
    stopped = should_stop if should_stop is not None else (lambda: False)
    out.mkdir(parents=True, exist_ok=True)
    full = FULL[0] <= {s.road for s in specs} and FULL[1] <= {s.controller for s in specs}
    tasks: list[tuple[Any, RunSpec, bool]] = [((s.road, s.controller), s, True) for s in specs]
    if full:
        tasks += [((i, road), spec, False) for i, road, spec in ablation_specs(specs[0].plant)]
    keys = [key for key, _, record in tasks if record]
    progress = progress or Counter('compare', len(specs))
    finished: dict[Any, RunResult] = {}
    failures: dict[Any, str] = {}
    with LocalExecutor(jobs) as executor:
        for (key, spec, record), (result, error) in executor.map_unordered(
                _task(out, force, stopped), tasks):
            name = f'{spec.controller} on {spec.road}'
            failure = error or (result.failure if result is not None else None)
            if failure:
                failures[key] = f'{name}: {failure}'
            elif result is not None and not result.stats.interrupted:
                finished[key] = result
                if record:
                    progress(sum(1 for k in keys if k in finished), len(specs), f'done: {name}')
    results = {k: (finished[k].metrics, finished[k].data) for k in keys if k in finished}
    if stopped() or (len(finished) + len(failures) < len(tasks)):
        raise StudyStopped(f'{len(results)} of {len(specs)} runs finished; their bags and those '
                           f'of the runs cut short are closed and readable in {out}; no tables '
                           'or figures written')
    extra = []
    if results:
        write_csv(results, out / 'metrics.csv')
        md = markdown(results)
        ablation_keys = [key for key, _, record in tasks if not record]
        if full and all(k in finished for k in ablation_keys):
            ablation = ablation_rows({k: finished[k].metrics for k in ablation_keys})
            md += '\n' + ablation_markdown(*ablation)
            extra = [Table(ABLATION_CAPTION, ablation[0], ablation[1], note=ablation[2])]
        (out / 'metrics.md').write_text(md)
    written = []
    if figures and results:
        vehicle = VehicleParams.from_values(specs[0].plant)
        for road in dict.fromkeys(r for r, _ in results):
            runs = {c: data for (r, c), (_, data) in results.items() if r == road}
            written += road_figures(runs, road, vehicle, out / 'figures')
    if results:
        comparison_report(out, results, written, command, specs, extra=extra)
    if failures:
        done = f'tables written for the other {len(results)}' if results else 'no tables'
        raise StudyFailed(f'{len(failures)} of {len(tasks)} runs failed ({done}): '
                          + '; '.join(failures[k] for k in failures))
    return out
