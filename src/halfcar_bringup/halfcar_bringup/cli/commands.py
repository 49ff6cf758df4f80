"""The ``halfcar`` subcommands: each turns its arguments into specs, runs them, reports.

Parsing lives in `cli.main`; what runs lives below (`run`, `studies`,
`metrics`, `report`): a command builds `RunSpec`s from its arguments, hands
them to `run.runner.run` or a study, and prints what came back.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import shlex
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from halfcar_bags.recover import recover
from halfcar_bags.target import check_target
from halfcar_controller import registry
from halfcar_plant.stop import StopFlag


from halfcar_bringup.metrics.bag import bag_metrics
from halfcar_bringup.report.html import sweep_report
from halfcar_bringup.report.live import LiveView
from halfcar_bringup.report.sweep_figures import FigureProcess, read_results, summary_markdown
from halfcar_bringup.run import param_files
from halfcar_bringup.run.outcome import (EXIT_FAILED, RunFailed, finish, json_safe,
                                         print_metrics, report_stats, run_failure, usable_jobs)
from halfcar_bringup.run.executors import check_address
from halfcar_bringup.run.presets import PRESETS
from halfcar_bringup.run.progress import Counter
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies import regress, sweep
from halfcar_bringup.studies.compare import StudyFailed, StudyStopped, bag_of, run_comparison
from halfcar_bringup.studies.replay import Tolerance, replay_open_loop
from halfcar_bringup.studies.suite import run_case
from halfcar_bringup.studies.suite_cases import load_suite
from halfcar_bringup.studies.study_dir import StudyLock, check_outputs_free


class CliError(Exception):
    """A user error: printed as one line on stderr, exit status 2."""


# -- from arguments to specs ---------------------------------------------------------------------

def node_sources(args) -> list[dict[str, dict[str, Any]]]:
    """Per-node overrides from --params files then --set items (later wins).

    Entries of a file for another namespace are left out, each with a note on stderr.
    """
    notes: list[str] = []
    sources = [param_files.load_params_file(p, notes=notes) for p in (args.params or [])]
    sources.append(param_files.parse_set(args.set or []))
    for line in notes:
        print(f'halfcar: note: {line}', file=sys.stderr)
    return sources


def run_sources(args) -> list[dict[str, dict[str, Any]]]:
    """`node_sources`, then ``--seed`` as ``road_node.seed``."""
    sources = node_sources(args)
    if getattr(args, 'seed', None) is not None:
        sources.append({'road_node': {'seed': args.seed}})
    return sources


def ensure_out_dir(out: Path) -> None:
    """Make `out` (and its parents) and prove a file can be written there, or refuse it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix='.halfcar-probe-')
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        reason = ('not a directory' if isinstance(err, FileExistsError)
                  else err.strerror or type(err).__name__)
        raise CliError(f'--out {param_files.path_text(out)}: cannot write a bag there '
                       f'({reason})') from None


def live_view(args, stop):
    """The `LiveView` of ``--live`` (started), or a do-nothing context without it."""
    if getattr(args, 'live', None) is None:
        if getattr(args, 'rate', None) is not None:
            raise CliError('--rate paces the live view: give --live too')
        return contextlib.nullcontext()
    return LiveView(args.live, rate=1.0 if args.rate is None else args.rate, should_stop=stop)


def tolerance_of(args) -> Tolerance:
    """The `Tolerance` of ``--tolerance`` and ``--rms-tolerance`` (one line if out of range)."""
    try:
        return Tolerance(args.tolerance, args.rms_tolerance)
    except ValueError as err:
        raise CliError(str(err)) from None


def command_line() -> str:
    """This invocation as a shell command line."""
    return 'halfcar ' + ' '.join(shlex.quote(a) for a in sys.argv[1:])


def add_study_options(q, what: str | None = 'study') -> None:
    """The options every study shares (sweep, suite, frontier, tune), checked by
    `study_workers`; `what` names the study in ``--resume``'s help (None: no ``--resume``)."""
    q.add_argument('--workers', type=int, help='local worker threads (default: the cores)')
    q.add_argument('--scheduler', metavar='ADDRESS',
                   help='an existing Dask scheduler, e.g. tcp://10.0.0.5:8786')
    if what is not None:
        q.add_argument('--resume', action='store_true',
                       help=f'complete an interrupted {what} in --out')
    q.add_argument('--no-figures', action='store_true')
    q.add_argument('--quiet', action='store_true', help='no progress lines')


def study_workers(args) -> int:
    """The local worker threads of a study (``--workers``, default every usable core), after
    checking ``--workers`` and ``--scheduler``: one line for either out of range."""
    cpus = usable_jobs()
    if args.workers is not None and not 1 <= args.workers <= cpus:
        raise CliError(f'--workers {args.workers} is not allowed: expected 1 to {cpus} '
                       '(the cores of this machine; use --scheduler for more)')
    if args.scheduler is not None:
        check_address(args.scheduler)
    return args.workers or cpus


def _kept(err, path: Path) -> str:
    return (f'{err.finished} of {err.total} runs finished, their rows are in {path}'
            if err.finished else f'no run had finished ({path} not written)')


def study_interrupted(err, path: Path, what: str, stop) -> int:
    """The line of a study that a signal stopped (`sweep.SweepStopped`); its exit status."""
    print(f'interrupted: {_kept(err, path)}; run the same command with --resume to complete '
          f'the {what}', file=sys.stderr)
    return stop.status or 130


def study_lost(err, path: Path, what: str) -> RunFailed:
    """The error of a study whose cluster went away (`sweep.SweepLost`)."""
    return RunFailed(f'{err.reason}: {_kept(err, path)}; run the same command with --resume to '
                     f'complete the {what} (without --scheduler it runs here)')


def _unique(names: Sequence[str], flag: str) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise CliError(f'{flag} names {n!r} twice: expected each once')
        seen.add(n)


def _report(result, what: str, stop, json_out: bool, rejected: int = 0, source=None) -> int:
    """The end of a run on the terminal: notes, why it failed or stopped, the metrics."""
    if rejected:
        print(f'rejected {rejected} non-finite road/profile samples of {source} (held the '
              'previous one)', file=sys.stderr)
    report_stats(result.stats, what)
    status = finish(result.stats, result.metrics, result.bag, stop)
    print(f'bag: {result.bag}' if result.bag is not None else 'bag: none (--no-bag)',
          file=sys.stderr if json_out else sys.stdout)
    print_metrics(result.metrics, json_out)
    return status


# -- commands ------------------------------------------------------------------------------------

def cmd_run(args) -> int:
    case = None
    if args.case is not None:
        for flag, given in (('--duration', args.duration), ('--seed', args.seed)):
            if given is not None:
                raise CliError(f'{flag} is not allowed with --case: the case fixes it')
        case = load_suite(args.suite).case(args.case)
    elif args.suite is not None:
        raise CliError('--suite names the file of --case: give --case too')
    else:
        spec = RunSpec.from_sources(args.controller, args.road, args.duration, run_sources(args))
    bag = None
    if not args.no_bag:
        ensure_out_dir(Path(args.out))
        bag = Path(args.out) / f'{args.controller}_{args.road or args.case}'
    with StopFlag() as stop, live_view(args, stop) as live:
        sinks = Sinks(bag=bag, force=args.force, live=live, progress=not args.quiet)
        result = (run_case(case, args.controller, node_sources(args), stop, sinks)
                  if case is not None else run(spec, sinks, stop))
    return _report(result, bag.name if bag is not None else 'run', stop, args.json)


def cmd_replay(args) -> int:
    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f'{bag}: no such bag')
    registry.get(args.controller)
    tolerance = tolerance_of(args)
    if args.rms_tolerance is not None and not args.open_loop:
        raise CliError('--rms-tolerance judges an open-loop replay: give --open-loop too')
    spec = RunSpec.from_bag(bag, args.controller, node_sources(args))
    if args.open_loop:
        report = replay_open_loop(spec, tolerance)
        print_metrics(report, args.json)
        beyond = tolerance.beyond(report)
        if beyond:
            verdict = ':' if report['nonfinite_samples'] else ' is beyond tolerance:'
            print(f'halfcar: {bag}: {args.controller}{verdict} {beyond}', file=sys.stderr)
            return EXIT_FAILED
        return 0
    out_dir = Path(args.out)
    ensure_out_dir(out_dir)
    out = out_dir / f'{bag.name}_replay_{args.controller}'
    check_target(out, args.force)
    with StopFlag() as stop, live_view(args, stop) as live:
        result = run(spec, Sinks(bag=out, force=args.force, live=live,
                                 progress=not args.quiet), stop)
    return _report(result, out.name, stop, args.json, spec.recorded.rejected, bag)


def cmd_regress(args) -> int:
    root = Path(args.dir)
    if not root.is_dir():
        raise CliError(f'{root}: no such folder of bags')
    tolerance = tolerance_of(args)
    sources = node_sources(args)
    RunSpec.from_sources(args.controller or 'passive', 'sine', None, sources)  # refuse now
    if args.update:
        for flag, given in (('--controller', args.controller), ('--junit', args.junit),
                            ('--json', args.json),
                            ('--rms-tolerance', args.rms_tolerance is not None)):
            if given:
                raise CliError(f'{flag} is not allowed with --update: it regenerates each bag '
                               'with the controller the bag names')
        return _update(root, sources)
    junit = Path(args.junit) if args.junit else None
    if junit is not None and junit.is_dir():
        raise CliError(f'--junit {junit}: is a folder: expected a file to write')
    start = time.monotonic()
    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat()

    def say(check):
        if check.reason:
            print(f'halfcar: regress: {check.name}: {check.verdict}: {check.reason}',
                  file=sys.stderr)

    checks = regress.regress(root, args.controller, sources, tolerance, on_check=say)
    wall = time.monotonic() - start
    if args.json:
        print(json.dumps(json_safe(regress.as_json(checks)), indent=2, allow_nan=False))
    else:
        print(regress.table(checks))
        print(regress.summary(checks, wall) + f'; tolerance {tolerance.text()}')
    if junit is not None:
        junit.parent.mkdir(parents=True, exist_ok=True)
        junit.write_text(regress.junit_xml(checks, root.name or str(root), wall, stamp,
                                           socket.gethostname(), tolerance), encoding='utf-8')
    return EXIT_FAILED if any(c.reason for c in checks) else 0


def _update(root: Path, sources) -> int:
    start = time.monotonic()

    def say(u):
        print(f'{u.name}: {u.outcome}', flush=True)

    done = regress.update(root, sources, on_update=say)
    replaced = [u for u in done if u.replaced]
    changed = sum(u.changed for u in replaced)
    print(f'{len(replaced)} of {len(done)} bags regenerated, {changed} changed on disk '
          f'({time.monotonic() - start:.1f} s); review with git diff --stat {root}, then commit')
    return 0 if len(replaced) == len(done) else EXIT_FAILED


def cmd_metrics(args) -> int:
    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f'{bag}: no such bag')
    metrics = bag_metrics(bag, args.params)
    print_metrics(metrics, args.json)
    failure = run_failure(None, metrics)
    if failure:
        raise RunFailed(f'{bag}: {failure}')
    return 0


def cmd_compare(args) -> int:
    cores = usable_jobs()
    jobs = min(2, cores) if args.jobs is None else args.jobs
    if not 1 <= jobs <= cores:
        raise CliError(f'--jobs {args.jobs} is not allowed: expected an integer in [1, {cores}] '
                       '(the cores this process may use)')
    for c in args.controllers:
        registry.get(c)
    for r in args.roads:
        if r not in PRESETS:
            raise CliError(f'--roads {r!r} is not known: expected one of {", ".join(PRESETS)}')
    _unique(args.controllers, '--controllers')
    _unique(args.roads, '--roads')
    sources = node_sources(args)
    specs = [RunSpec.from_sources(c, r, None, sources) for r in args.roads
             for c in args.controllers]
    out = Path(args.out)
    ensure_out_dir(out)
    with StudyLock(out, 'compare'), StopFlag() as stop:   # one study writes into out
        for s in specs:  # refuse before anything runs
            check_target(bag_of(out, s), args.force)
        try:
            run_comparison(specs, out, jobs=jobs, should_stop=stop,
                           figures=not args.no_figures, force=args.force,
                           command=command_line())
        except StudyStopped as err:
            print(f'interrupted: {err}', file=sys.stderr)
            return stop.status or 130
        except StudyFailed as err:
            raise RunFailed(str(err)) from None
    figures = '' if args.no_figures else f' and {out}/figures/'
    print(f'wrote {out}/metrics.md, {out}/metrics.csv, {out}/report.html{figures}')
    return 0


SWEEP_OUTPUTS = (sweep.RESULTS, 'summary.md', 'report.html', 'figures')


def cmd_sweep(args) -> int:
    workers = study_workers(args)
    grid = sweep.parse_grid(args.grid or [])
    given = param_files.parse_set(args.set or [])
    for name in grid:
        node, param = name.split('.', 1)
        if param in given.get(node, {}):
            raise CliError(f'{name} is given by --grid and by --set: give its values in --grid '
                           'only')
    study = sweep.Study(tuple(args.controllers), args.road, grid, sweep.parse_seeds(args.seeds),
                        args.duration, tuple(node_sources(args)))
    study.validate()
    out = Path(args.out)
    check_outputs_free(out, SWEEP_OUTPUTS)
    path = out / sweep.RESULTS
    command = command_line()
    start = time.monotonic()
    with contextlib.nullcontext() if args.no_figures else FigureProcess() as drawer:
        with StopFlag() as stop:
            try:
                results = sweep.run_study(study, out, workers=workers,
                                          scheduler=args.scheduler, resume=args.resume,
                                          bags=args.bags, should_stop=stop,
                                          progress=None if args.quiet else Counter('sweep'))
            except sweep.SweepStopped as err:
                return study_interrupted(err, path, 'study', stop)
            except sweep.SweepLost as err:
                raise study_lost(err, path, 'study') from None
        wall = time.monotonic() - start
        if drawer is not None:   # the child draws while this process writes the summary
            drawer.ask(results.path, out / 'figures')
        rows = read_results(results.path)
        title = f'Sweep: {", ".join(study.controllers)} on the {study.road} road'
        (out / 'summary.md').write_text(summary_markdown(rows, title, command))
        figures = [] if drawer is None else drawer.collect(rows)
    sweep_report(out, rows, figures, title, command)
    steps = sum(int(r['samples']) for r in rows if r.get('samples', '').isdigit())
    print(f'{len(rows)} runs in {wall:.1f} s ({steps / max(wall, 1e-9):.3g} vehicle-steps/s): '
          f'{results.path}, {out / "summary.md"}, {out / "report.html"}'
          + ('' if args.no_figures else f', {out / "figures"}/'))
    failed = [r['status'] for r in rows if r.get('status', '').startswith('failed')]
    if rows and len(failed) == len(rows):
        raise RunFailed(f'every run of the study failed (the first: {failed[0][:160]}); see '
                        f'{results.path}')
    return 0


def cmd_recover(args) -> int:
    report = recover(args.bag, args.out, force=args.force)
    print(report.summary())
    return 0
