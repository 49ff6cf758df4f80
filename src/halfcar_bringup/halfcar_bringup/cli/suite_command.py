"""``halfcar suite`` and ``halfcar frontier``: the frozen benchmark suite, and the trade-off
curves of each controller's main gain on one of its cases (docs/suite.md)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from halfcar_controller import registry
from halfcar_plant.stop import StopFlag

from halfcar_bringup.cli.commands import (command_line, node_sources, study_interrupted,
                                          study_lost, study_workers)
from halfcar_bringup.report.html import Table, fmt, suite_report, write_report
from halfcar_bringup.report.suite_figures import (frequency_figure, frontier_figure,
                                                  leaderboard_figure)
from halfcar_bringup.report.sweep_figures import read_results
from halfcar_bringup.run.outcome import RunFailed, json_safe
from halfcar_bringup.run.progress import Counter
from halfcar_bringup.studies import sweep
from halfcar_bringup.studies.frontier import FRONTIER_CSV, frontier_study
from halfcar_bringup.studies.leaderboard import REFERENCE, flagged, leaderboard, markdown, value
from halfcar_bringup.studies.suite import SUITE_CSV, SuiteStudy, run_suite
from halfcar_bringup.studies.study_dir import check_outputs_free
from halfcar_bringup.studies.suite_cases import load_suite

SUITE_OUTPUTS = (SUITE_CSV, 'suite.md', 'suite.json', 'report.html', 'figures')
"""What ``halfcar suite`` writes into --out besides its lock and study.json."""
FRONTIER_OUTPUTS = (FRONTIER_CSV, 'report.html', 'figures')

def list_cases(suite) -> int:
    print(f'{suite.tag}  ({suite.path})')
    for c in suite.cases:
        road = ', '.join(f'{k}={v}' for k, v in c.road.items())
        car = ', '.join(f'{k}={v}' for k, v in c.plant.items()) or 'paper car'
        print(f'  {c.name:32s} {c.family:10s} {c.duration:7.3f} s  {road}; {car}')
    print(f'{len(suite.cases)} cases, {sum(c.duration for c in suite.cases):.0f} s of driving '
          'per controller')
    return 0


def cmd_suite(args) -> int:
    suite = load_suite(args.file)
    if args.list:
        return list_cases(suite)
    workers = study_workers(args)
    controllers = tuple(args.controllers or registry.PAPER_CONTROLLERS)
    if REFERENCE not in controllers:   # every entry of the leaderboard is against it
        controllers = (REFERENCE, *controllers)
    study = SuiteStudy(suite, controllers, suite.select(args.family, args.case),
                       tuple(node_sources(args)))
    study.validate()
    out = Path(args.out)
    check_outputs_free(out, SUITE_OUTPUTS)
    path = out / SUITE_CSV
    start = time.monotonic()
    cpu0 = time.process_time()
    with StopFlag() as stop:
        try:
            results = run_suite(study, out, workers=workers,
                                scheduler=args.scheduler, resume=args.resume, should_stop=stop,
                                progress=None if args.quiet else Counter('suite'))
        except sweep.SweepStopped as err:
            return study_interrupted(err, path, 'suite', stop)
        except sweep.SweepLost as err:
            raise study_lost(err, path, 'suite') from None
    wall, cpu = time.monotonic() - start, time.process_time() - cpu0
    rows = read_results(results.path)
    board, flags = leaderboard(rows), flagged(rows)
    command = command_line()
    (out / 'suite.md').write_text(markdown(board, flags, suite.tag, command))
    steps = sum(int(r['samples']) for r in rows if r.get('samples', '').isdigit())
    summary = {'suite': suite.tag, 'file': str(suite.path), 'sha256': suite.sha256,
               'command': command, 'controllers': list(controllers),
               'cases': [c.name for c in study.cases], 'runs': len(rows),
               'wall_s': wall, 'cpu_s': cpu, 'vehicle_steps': steps,
               'leaderboard': board, 'limits_broken': [list(f) for f in flags]}
    (out / 'suite.json').write_text(json.dumps(json_safe(summary), indent=2) + '\n')
    figures = []
    if not args.no_figures:
        figures = [p for p in (leaderboard_figure(board, out / 'figures'),
                               frequency_figure(rows, out / 'figures')) if p is not None]
    suite_report(out, board, flags, figures, suite.tag, command)
    print(f'{suite.tag}: {len(rows)} runs in {wall:.1f} s wall, {cpu:.1f} s CPU '
          f'({steps / max(wall, 1e-9):.3g} vehicle-steps/s); {len(flags)} broke a limit; '
          f'{path}, {out / "suite.md"}, {out / "suite.json"}, {out / "report.html"}')
    failed = [r['status'] for r in rows if r.get('status', '').startswith('failed')]
    if rows and failed:
        raise RunFailed(f'{len(failed)} runs of the suite failed (the first: '
                        f'{failed[0][:160]}); see {path}')
    return 0


def cmd_frontier(args) -> int:
    workers = study_workers(args)
    suite = load_suite(args.file)
    study = frontier_study(suite, tuple(args.controllers or registry.CONTROLLERS), args.case,
                           tuple(node_sources(args)))
    study.validate()
    out = Path(args.out)
    check_outputs_free(out, FRONTIER_OUTPUTS)
    start = time.monotonic()
    with StopFlag() as stop:
        try:
            results = run_suite(study, out, workers=workers,
                                scheduler=args.scheduler, resume=args.resume, should_stop=stop,
                                progress=None if args.quiet else Counter('frontier'),
                                results_name=FRONTIER_CSV)
        except sweep.SweepStopped as err:
            return study_interrupted(err, out / FRONTIER_CSV, 'frontier', stop)
        except sweep.SweepLost as err:
            raise study_lost(err, out / FRONTIER_CSV, 'frontier') from None
    rows = read_results(results.path)
    figures = [] if args.no_figures else [frontier_figure(rows, out / 'figures')]
    tables = [Table(f'Frontier on {args.case}: {suite.tag}',
                    ['controller', 'parameter', 'value', 'Wk RMS z̈c', 'RMS tyre load/static',
                     'RMS travel [m]', 'status'],
                    [[r['controller'], r['parameter'] or '–', r['value'] or '–',
                      fmt(value(r, 'heave_acc_wk_rms_mps2')), fmt(value(r, 'tyre_load_rms_ratio')),
                      fmt(value(r, 'deflection_rms_m')), r['status']] for r in rows])]
    write_report(out / 'report.html', 'Comfort / road-holding / travel frontier', tables,
                 [f for f in figures if f is not None], [command_line()],
                 'Each controller at its defaults and with its main gain scaled (docs/suite.md).')
    print(f'{len(rows)} runs in {time.monotonic() - start:.1f} s: {results.path}, '
          f'{out / "report.html"}')
    return 0
