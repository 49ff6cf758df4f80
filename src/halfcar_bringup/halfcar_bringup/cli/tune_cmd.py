"""``halfcar tune``: its arguments and its command (the study is `studies.tune`)."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from halfcar_plant.stop import StopFlag

from halfcar_bringup.cli.commands import (CliError, add_study_options, node_sources,
                                          study_workers)
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies import tune
from halfcar_bringup.studies.tune_store import run_tune

SAMPLERS = ('auto', 'tpe', 'nsga2', 'cmaes')


def add_parser(sub, controllers, add_params) -> None:
    """The ``tune`` subcommand on the subparsers `sub`."""
    q = sub.add_parser('tune', help="tune a controller's parameters on Optuna against the cases")
    q.add_argument('--controller', required=True, choices=controllers)
    q.add_argument('--param', action='append', metavar='NODE.PARAM=LOW:HIGH[:log]',
                   help='a tuned parameter and its range (log-uniform with :log); repeatable')
    q.add_argument('--objective', action='append', metavar='METRIC[:REDUCTION]',
                   help=f'a metric to minimise (default {tune.DEFAULT_OBJECTIVE}) reduced over '
                        'the cases by ratio (mean of metric / the passive car\'s, the '
                        'default), mean or max; several: NSGA-II')
    q.add_argument('--part', default='presets', metavar='PART',
                   help=f'the cases tuned on: {", ".join(tune.PARTS)}, suite or suite:FAMILY '
                        '(default presets; grid: the presets on the six-car mass grid)')
    q.add_argument('--check-part', default='grid', metavar='PART',
                   help='the cases of the tuned-against-default table (default grid; as '
                        '--part)')
    q.add_argument('--trials', type=int, required=True, help='trials of the study (its budget)')
    q.add_argument('--sampler', default='auto', choices=SAMPLERS,
                   help='auto: TPE for one objective, NSGA-II for several')
    q.add_argument('--seed', type=int, default=1, help='sampler seed (default 1)')
    q.add_argument('--out', required=True, help='the study directory (study.journal, '
                   'best.yaml, trials.csv, figures/, tuned_vs_default.md)')
    add_study_options(q, None)   # the journal resumes by itself: no --resume
    add_params(q)
    q.set_defaults(func=cmd_tune)


def _progress(done: int, total: int) -> None:
    print(f'tune: {done}/{total} trials', file=sys.stderr, flush=True)


def cmd_tune(args) -> int:
    """Run, resume or join the study in --out; print where its outputs are."""
    workers = study_workers(args)
    if not 1 <= args.trials <= 100_000:
        raise CliError(f'--trials {args.trials} is not allowed: expected 1 to 100000')
    ranges = tuple(tune.parse_range(p, args.controller) for p in args.param or [])
    with warnings.catch_warnings():   # a 10-step probe: its spectral metrics are undefined
        warnings.simplefilter('ignore')
        metric_names = list(run(RunSpec.from_sources('passive', 'bump', 0.01), Sinks()).metrics)
    study = tune.TuneStudy(
        args.controller, ranges,
        tuple(tune.parse_objective(o, metric_names)
              for o in (args.objective or [tune.DEFAULT_OBJECTIVE])),
        args.part, args.sampler, args.seed, tuple(node_sources(args)))
    study.validate()
    out = Path(args.out)
    with StopFlag() as stop:
        finished, s, best = run_tune(study, out, args.trials, workers,
                                     args.scheduler, stop, None if args.quiet else _progress,
                                     not args.no_figures, args.check_part)
    if not finished:
        print(f'interrupted: the finished trials are in {out / "study.journal"}; run the same '
              'command to complete the study', file=sys.stderr)
        return stop.status or 130
    if best is None:
        print(f'{args.trials} trials: none within every limit; see {out / "trials.csv"}')
        return 1
    values = ', '.join(f'{k}={v:.6g}' for k, v in best.params.items())
    print(f'best: trial {best.number}: {values}; objectives '
          + ', '.join(f'{o.name} {v:.4f}' for o, v in zip(study.objectives, best.values)))
    print(f'{out / "best.yaml"}, {out / "trials.csv"}, {out / "tuned_vs_default.md"}'
          + ('' if args.no_figures else f', {out / "figures"}/'))
    return 0
