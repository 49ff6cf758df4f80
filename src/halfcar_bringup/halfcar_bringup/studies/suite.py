"""``halfcar suite``: every case of the frozen suite for a set of controllers.

The study is (controller, case) pairs run on the executor of ``halfcar sweep``
(threads of this process, or a Dask cluster with ``--scheduler``) through the
sweep's driver (`sweep.run_study`: the lock, study.json, rows appended as they
finish, ``--resume``).  A row is the run's metrics, the tone fit of a
frequency-response case, its status (a broken limit is flagged, never
dropped) and the suite's tag.  The cases are `studies.suite_cases`; the
tables and figures `studies.leaderboard` and `report.suite_figures`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from halfcar_controller import registry
from halfcar_plant.parameters import ParameterError

from halfcar_bringup.metrics.tone import ToneFit
from halfcar_bringup.run.runner import RunResult, Sinks, run
from halfcar_bringup.run.spec import Sources
from halfcar_bringup.studies import sweep
from halfcar_bringup.studies.study_dir import IDENTITY_VERSION, ResultsFile
from halfcar_bringup.studies.suite_cases import Case, Suite, SuiteError

SUITE_CSV = 'suite.csv'
KEY_COLUMNS = ('controller', 'case')


@dataclass(frozen=True)
class SuitePoint:
    """One run of the suite: a controller on a case (a frontier's: with one gain changed)."""

    controller: str
    case: Case
    setting: tuple[tuple[str, Any], ...] = ()
    """(``NODE.PARAM``, value) of a frontier point; none in the suite itself"""

    def key(self) -> tuple[str, ...]:
        return (self.controller, self.case.name,
                *(text for name, v in self.setting for text in (name, sweep.format_value(v))))

    def sources(self, base: Sources) -> list:
        """`base`, then this point's setting, as per-node sources."""
        per_node: dict[str, dict[str, Any]] = {}
        for name, value in self.setting:
            node, param = name.split('.', 1)
            per_node.setdefault(node, {})[param] = value
        return [*base, per_node] if per_node else list(base)


@dataclass(frozen=True)
class SuiteStudy:
    """The suite's cases (all or a selection) for `controllers`, with controller `base` settings."""

    suite: Suite
    controllers: tuple[str, ...]
    cases: tuple[Case, ...]
    base: Sources = field(default=())

    columns = KEY_COLUMNS

    def points(self):
        """Study order: controller, then case in file order."""
        for c in self.controllers:
            for case in self.cases:
                yield SuitePoint(c, case)

    def __len__(self) -> int:
        return len(self.controllers) * len(self.cases)

    def identity(self) -> dict[str, Any]:
        """Every input that changes a row of suite.csv (``study.json``)."""
        settings = {f'{node}.{param}': sweep.format_value(v) for source in self.base
                    for node, params in source.items() for param, v in params.items()}
        return {'halfcar_study': IDENTITY_VERSION, 'suite': self.suite.tag,
                'controllers': list(self.controllers), 'cases': [c.name for c in self.cases],
                '--params/--set': settings}

    def validate(self) -> None:
        """Refuse a bad study before anything runs: every (controller, case) is built once."""
        if not self.controllers:
            raise SuiteError('--controllers: expected at least one controller')
        if len(set(self.controllers)) != len(self.controllers):
            raise SuiteError('--controllers: each controller once')
        for c in self.controllers:
            registry.get(c)
        if not self.cases:
            raise SuiteError('the selection has no case')
        for p in self.points():
            try:
                p.case.spec(p.controller, p.sources(self.base))
            except ParameterError as err:
                raise SuiteError(f'{p.controller} on {p.case.name}: {err}') from None


def run_case(case: Case, controller: str, base: Sources = (),
             should_stop: Callable[[], bool] | None = None,
             sinks: Sinks = Sinks()) -> RunResult:
    """One case, as a row of the suite has it: the metrics, with the tone fit of a
    frequency-response case added (``fr_*``)."""
    tone = _tone(case)
    extra = (*sinks.extra, tone) if tone is not None else sinks.extra
    result = run(case.spec(controller, base), replace(sinks, extra=extra), should_stop)
    if tone is not None:
        result.metrics.update(tone.result())
    return result


def _tone(case: Case) -> ToneFit | None:
    return ToneFit(case.tone_hz, case.steady_state_from) if case.tone_hz else None


def run_points(study: SuiteStudy, points: Sequence[SuitePoint], bags: str | None = None,
               should_stop: Callable[[], bool] | None = None) -> list[dict]:
    """Run `points` (one task, one batch): one row each, its status ``ok``, ``limit: ...`` or
    ``failed``; the runs a stop cut short, and those after them, have no row."""
    rows: list[dict | None] = []
    todo = []
    for p in points:
        row: dict[str, Any] = dict(zip(study.columns, p.key()))
        row.update(family=p.case.family, suite=study.suite.tag)
        rows.append(row)
        try:
            tone = _tone(p.case)
            todo.append((len(rows) - 1, p.case.spec(p.controller, p.sources(study.base)),
                         Sinks(extra=(tone,) if tone is not None else ()), tone))
        except Exception as err:   # noqa: BLE001 - the row carries the reason
            row['status'] = sweep.failed(err)
    results = sweep.batch_results([t[1] for t in todo], [t[2] for t in todo], should_stop)
    for (i, _, _, tone), result in zip(todo, results):
        if isinstance(result, Exception):
            rows[i]['status'] = sweep.failed(result)
        elif result.stats.interrupted:
            rows[i] = None
        else:
            rows[i]['status'] = sweep.status_of(result.metrics, result.stats.nonfinite)
            rows[i].update(result.metrics)
            if tone is not None:
                rows[i].update(tone.result())
    if None in rows:
        rows = rows[:rows.index(None)]
    return rows


def run_suite(study: SuiteStudy, out: Path, workers: int = 0, scheduler: str | None = None,
              resume: bool = False, progress: Callable[[int, int], None] | None = None,
              should_stop: Callable[[], bool] | None = None,
              results_name: str = SUITE_CSV) -> ResultsFile:
    """Run every (controller, case) of `study` not yet in ``out/suite.csv`` (`results_name`).

    Raises `sweep.SweepStopped` / `sweep.SweepLost` as the sweep does (rows kept on disk).
    """
    return sweep.run_study(study, out, workers=workers, scheduler=scheduler, resume=resume,
                           progress=progress, should_stop=should_stop, runner=run_points,
                           results_name=results_name, what='suite')
