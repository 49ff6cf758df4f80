# PYTHON_ARGCOMPLETE_OK
"""``halfcar``: run, compare, replay and measure the half-car without ROS (SPEC section 5).

Every error is one line on stderr; exit statuses are those of `outcome`
(docs/cli.md).
"""

from __future__ import annotations

import gc
import os
import signal
import sys

# One BLAS thread: the core's arrays are small, and OpenBLAS's idle worker threads spin
# on the other core after each call (numpy's and scipy's each: 0.3 s of CPU in a 2 s run,
# taken from the bag compressor's core).  Set before numpy loads; a user's value wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
# No collections while the modules load (~15 % of the loading time); `_end_of_loading`
# freezes what loaded out of the collector's sight.
gc.disable()


def _sigint_while_loading(signum, frame):
    """SIGINT while the modules load: remembered and acted on once they have loaded.

    Raising here would surface inside importlib's or numpy's own frames (a traceback, or
    an ImportError); a flag cannot.
    """
    _sigint_while_loading.seen = True


_sigint_while_loading.seen = False
try:
    _previous_sigint = signal.signal(signal.SIGINT, _sigint_while_loading)
except ValueError:  # not the main thread: nothing to guard
    _previous_sigint = None

import argparse
import contextlib
import json
import shlex
import tempfile
import threading
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

from halfcar_controller import registry
from halfcar_plant.parameters import PLANT_PARAMETERS, ParameterError, resolve, shown
from halfcar_plant.stop import SignalInterrupt, StopFlag

from halfcar_bringup.run import param_files as config
from halfcar_bringup.run.outcome import (EXIT_BAD_INPUT, EXIT_FAILED, RunFailed,  # noqa: F401
                      finish, format_metrics, print_metrics, report_stats, run_failure,
                      usable_jobs)
from halfcar_bringup.run.ros_params import embedded_spec, run_parameters
from halfcar_bringup.run.runner import bag_metrics, prepare_bag_dir, record_run, run_metadata  # noqa: F401
from halfcar_bringup.run.spec import PRESETS, RunSpec, build

DEFAULT_OUT = 'bags'


class CliError(Exception):
    """A user error: printed as one line on stderr, exit status 2."""


# -- building runs ------------------------------------------------------------------------------

def node_sources(args) -> list[dict[str, dict[str, Any]]]:
    """Per-node overrides from --params files then --set items (later wins).

    Entries of a file for another namespace are left out, each with a note on stderr.
    """
    notes: list[str] = []
    sources = [config.load_params_file(p, notes=notes) for p in (args.params or [])]
    sources.append(config.parse_set(args.set or []))
    for line in notes:
        print(f'halfcar: note: {line}', file=sys.stderr)
    return sources


def make_spec(controller: str, road: str, duration, sources, seed=None) -> RunSpec:
    """A `RunSpec` whose every override is checked against its node's table, before any I/O.

    The values come from `run_config.run_parameters`, the builder of the ROS
    parameter files, so a ROS run and an embedded run of the same inputs agree.
    """
    registry.get(controller)
    if road not in PRESETS:
        raise CliError(f'--road {road!r} is not known: expected one of {", ".join(PRESETS)}')
    if seed is not None:
        sources = [*sources, {'road_node': {'seed': seed}}]
    if duration is not None:
        RunSpec(controller, road, duration).resolved_duration()  # its own message
    params = run_parameters(controller, road, duration, sources=sources)
    plant = params['plant_node']
    steps = round(plant['duration'] * plant['rate_hz'])
    if steps < 1:
        raise CliError(f'duration = {shown(plant["duration"])} s is less than half a step '
                       f'(dt = {1.0 / plant["rate_hz"]:g} s): expected at least one step')
    spec = embedded_spec(controller, road, params)
    build(spec)  # combinations only the cores can judge
    return spec


def replay_spec(bag: Path, controller: str, sources) -> RunSpec:
    """Validate replay overrides exactly as `make_spec` does for a run, on the bag's vehicle.

    The plant parameters stored in the bag come first, then `sources`; the
    road preset is the bag's (or sine, for a bag without halfcar metadata).
    """
    from halfcar_bags.reader import read_metadata

    meta = read_metadata(bag) or {}
    try:
        recorded = json.loads(meta.get('halfcar.plant_parameters', '{}'))
        if not isinstance(recorded, dict):
            raise ValueError('not a mapping')
        resolve(PLANT_PARAMETERS, recorded, node='plant_node')
    except (ValueError, TypeError) as err:
        raise CliError(f'{bag}: the plant parameters in its metadata are not usable '
                       f'({" ".join(str(err).split())[:120]})') from None
    road = meta.get('halfcar.road')
    road = road if road in PRESETS else 'sine'
    return make_spec(controller, road, None, [{'plant_node': recorded}, *sources])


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
        raise CliError(f'--out {config.path_text(out)}: cannot write a bag there '
                       f'({reason})') from None


# -- commands -----------------------------------------------------------------------------------

def cmd_run(args) -> int:
    spec = make_spec(args.controller, args.road, args.duration, node_sources(args), args.seed)
    bag = None
    if not args.no_bag:
        ensure_out_dir(Path(args.out))
        bag = Path(args.out) / f'{args.controller}_{args.road}'
    with StopFlag() as stop, live_view(args, stop) as live:
        metrics, stats = record_run(spec, bag, quiet=args.quiet, should_stop=stop,
                                    force=args.force, live=live)
    report_stats(stats, bag.name if bag is not None else 'run')
    status = finish(stats, metrics, bag, stop)
    print(f'bag: {bag}' if bag is not None else 'bag: none (--no-bag)',
          file=sys.stderr if args.json else sys.stdout)
    print_metrics(metrics, args.json)
    return status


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


def _unique(names: Sequence[str], flag: str) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise CliError(f'{flag} names {n!r} twice: expected each once')
        seen.add(n)


def live_view(args, stop):
    """The `LiveView` of ``--live`` (started), or a do-nothing context without it."""
    import contextlib

    if getattr(args, 'live', None) is None:
        if getattr(args, 'rate', None) is not None:
            raise CliError('--rate paces the live view: give --live too')
        return contextlib.nullcontext()
    from halfcar_bringup.report.live import LiveView

    return LiveView(args.live, rate=1.0 if args.rate is None else args.rate, should_stop=stop)


def command_line() -> str:
    """This invocation as a shell command line."""
    return 'halfcar ' + ' '.join(shlex.quote(a) for a in sys.argv[1:])


def cmd_compare(args) -> int:
    from halfcar_bringup.studies.compare import StudyFailed, StudyStopped, run_comparison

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
    specs = [make_spec(c, r, None, sources) for r in args.roads for c in args.controllers]
    out = Path(args.out)
    ensure_out_dir(out)
    for s in specs:  # refuse before anything runs
        prepare_bag_dir(out / f'{s.controller}_{s.road}', args.force)
    with StopFlag() as stop:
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


def cmd_replay(args) -> int:
    from halfcar_bringup.studies.replay import replay_closed_loop, replay_open_loop

    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f'{bag}: no such bag')
    registry.get(args.controller)
    if not (0.0 <= args.tolerance < float('inf')):
        raise CliError(f'--tolerance {args.tolerance!r} is not allowed: expected a finite '
                       'number of newtons >= 0')
    sources = node_sources(args)
    replay_spec(bag, args.controller, sources)
    if args.open_loop:
        report = replay_open_loop(bag, args.controller, sources, tolerance=args.tolerance)
        print_metrics(report, args.json)
        return 0
    out_dir = Path(args.out)
    ensure_out_dir(out_dir)
    out = out_dir / f'{bag.name}_replay_{args.controller}'
    prepare_bag_dir(out, args.force)
    with StopFlag() as stop, live_view(args, stop) as live:
        metrics, rejected, stats = replay_closed_loop(bag, args.controller, sources, out,
                                                      should_stop=stop, force=args.force,
                                                      sink=live, quiet=args.quiet)
    if rejected:
        print(f'rejected {rejected} non-finite road/profile samples of {bag} (held the previous '
              'one)', file=sys.stderr)
    report_stats(stats, out.name)
    status = finish(stats, metrics, out, stop)
    print(f'bag: {out}', file=sys.stderr if args.json else sys.stdout)
    print_metrics(metrics, args.json)
    return status


def cmd_sweep(args) -> int:
    from halfcar_bringup.studies import sweep
    from halfcar_bringup.run.progress import Counter
    from halfcar_bringup.report.html import sweep_report
    from halfcar_bringup.report.sweep_figures import FigureProcess, read_results, summary_markdown

    cpus = usable_jobs()
    if args.workers is not None and not 1 <= args.workers <= cpus:
        raise CliError(f'--workers {args.workers} is not allowed: expected 1 to {cpus} '
                       '(the cores of this machine; use --scheduler for more)')
    study = sweep.Study(tuple(args.controllers), args.road, sweep.parse_grid(args.grid or []),
                        sweep.parse_seeds(args.seeds), args.duration, tuple(node_sources(args)))
    study.validate()
    out = Path(args.out)
    command = command_line()
    start = time.monotonic()
    with contextlib.nullcontext() if args.no_figures else FigureProcess() as drawer:
        try:
            with SignalInterrupt() as stop:
                results = sweep.run_study(study, out, workers=args.workers or cpus,
                                          scheduler=args.scheduler, resume=args.resume,
                                          bags=args.bags,
                                          progress=None if args.quiet else Counter('sweep'))
        except KeyboardInterrupt:
            print(f'interrupted: the finished runs are in {out / sweep.RESULTS}; '
                  'run the same command with --resume to complete the study', file=sys.stderr)
            return stop.status or 130
        wall = time.monotonic() - start
        rows = read_results(results.path)
        title = f'Sweep: {", ".join(study.controllers)} on the {study.road} road'
        (out / 'summary.md').write_text(summary_markdown(rows, title, command))
        figures = [] if drawer is None else drawer.write(results.path, out / 'figures', rows)
    sweep_report(out, rows, figures, title, command)
    steps = sum(int(r['samples']) for r in rows if r.get('samples', '').isdigit())
    print(f'{len(rows)} runs in {wall:.1f} s ({steps / max(wall, 1e-9):.3g} vehicle-steps/s): '
          f'{results.path}, {out / "summary.md"}, {out / "report.html"}'
          + ('' if args.no_figures else f', {out / "figures"}/'))
    return 0


def cmd_recover(args) -> int:
    from halfcar_bags.recover import recover

    report = recover(args.bag, args.out, force=args.force)
    print(report.summary())
    return 0


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message):
        print(f'{self.prog}: error: {" ".join(message.split())[:300]}', file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def version() -> str:
    """The installed halfcar_bringup version."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version('halfcar_bringup')
    except PackageNotFoundError:
        return 'unknown (not installed)'


def positive_float(text: str) -> float:
    """A float > 0 (argparse type), else one line naming the allowed range."""
    try:
        value = float(text)
    except ValueError:
        value = float('nan')
    if not value > 0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'{text!r} is not allowed: expected a number > 0')
    return value


def port_number(text: str) -> int:
    """A TCP port 0 to 65535 (argparse type); 0 picks a free one."""
    if not text.isdigit() or not 0 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f'{text!r} is not allowed: expected a TCP port 0 to '
                                         '65535 (0: any free port)')
    return int(text)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    from halfcar_bringup.report.live import DEFAULT_PORT

    controllers = list(registry.CONTROLLERS)
    roads = list(PRESETS)
    p = Parser(prog='halfcar', description='Half-car active suspension: '
                                'embedded graph, bags and metrics (no ROS needed).')
    p.add_argument('--version', action='version', version=f'%(prog)s {version()}')
    sub = p.add_subparsers(dest='command', required=True)

    def add_live(q):
        q.add_argument('--live', nargs='?', type=port_number, const=DEFAULT_PORT, metavar='PORT',
                       help='serve the run to Foxglove over WebSocket on 127.0.0.1:PORT '
                            f'(default {DEFAULT_PORT}); waits for a client to subscribe')
        q.add_argument('--rate', type=positive_float, metavar='X',
                       help='with --live: pace the run at X times real time (default 1)')

    def add_params(q):
        q.add_argument('--params', action='append', metavar='YAML',
                       help='ROS 2 parameter file (node: ros__parameters: ...); repeatable')
        q.add_argument('--set', action='append', metavar='NODE.PARAM=VALUE',
                       help='override one parameter, e.g. plant_node.sprung_mass=550; repeatable')

    q = sub.add_parser('run', help='run the embedded graph once and record a bag')
    q.add_argument('--controller', required=True, choices=controllers)
    q.add_argument('--road', required=True, choices=roads)
    q.add_argument('--duration', type=float, help='simulated seconds (default: the preset)')
    q.add_argument('--seed', type=int, help='random-road seed (road_node.seed)')
    q.add_argument('--out', default=DEFAULT_OUT, help='directory for the bag (default: bags)')
    q.add_argument('--json', action='store_true', help='print the metrics as JSON')
    q.add_argument('--quiet', action='store_true', help='no progress lines')
    q.add_argument('--no-bag', action='store_true', help='no recording: metrics only (studies)')
    q.add_argument('--force', action='store_true', help='replace an existing bag')
    add_live(q)
    add_params(q)
    q.set_defaults(func=cmd_run)

    q = sub.add_parser('compare', help='every controller on every road: bags, tables, figures')
    q.add_argument('--roads', nargs='+', default=roads, metavar='ROAD')
    q.add_argument('--controllers', nargs='+', default=controllers, metavar='CONTROLLER')
    q.add_argument('--out', default=DEFAULT_OUT)
    q.add_argument('--jobs', type=int, help='parallel runs, 1 to the number of cores '
                   '(default 2, or 1 on one core)')
    q.add_argument('--no-figures', action='store_true')
    q.add_argument('--force', action='store_true', help='replace existing bags')
    add_params(q)
    q.set_defaults(func=cmd_compare)

    q = sub.add_parser('replay', help="closed loop driven by a bag's road/profile")
    q.add_argument('bag')
    q.add_argument('--controller', required=True, choices=controllers)
    q.add_argument('--open-loop', action='store_true',
                   help="feed the bag's body/corners to the controller and compare its forces")
    q.add_argument('--tolerance', type=float, default=0.0, metavar='N',
                   help='--open-loop: force difference [N] above which a step differs '
                   '(default 0: any difference)')
    q.add_argument('--json', action='store_true', help='print the report or metrics as JSON')
    q.add_argument('--out', default=DEFAULT_OUT)
    q.add_argument('--force', action='store_true', help='replace an existing bag')
    q.add_argument('--quiet', action='store_true', help='no progress lines')
    add_live(q)
    add_params(q)
    q.set_defaults(func=cmd_replay)

    q = sub.add_parser('sweep', help='a robustness study over a parameter grid, on Dask')
    q.add_argument('--controllers', nargs='+', required=True, metavar='CONTROLLER',
                   choices=controllers)
    q.add_argument('--road', required=True, choices=roads)
    q.add_argument('--grid', action='append', metavar='NODE.PARAM=V1,V2,...',
                   help='values of one parameter (a scalar sets both wheels of a pair); '
                        'repeatable: the runs are the Cartesian product')
    q.add_argument('--seeds', default='1', metavar='A:B',
                   help='road seeds A to B, both included (default 1)')
    q.add_argument('--duration', type=float, help='simulated seconds per run (default: preset)')
    q.add_argument('--out', required=True, help='directory for results.csv, summary.md, figures')
    q.add_argument('--workers', type=int, help='local worker threads (default: the cores)')
    q.add_argument('--scheduler', metavar='ADDRESS',
                   help='an existing Dask scheduler, e.g. tcp://10.0.0.5:8786')
    q.add_argument('--resume', action='store_true', help='complete an interrupted study in --out')
    q.add_argument('--bags', action='store_true', help='also record a bag per run (slow)')
    q.add_argument('--no-figures', action='store_true')
    q.add_argument('--quiet', action='store_true', help='no progress lines')
    add_params(q)
    q.set_defaults(func=cmd_sweep)

    q = sub.add_parser('metrics', help='the metrics of any bag with the SPEC topics')
    q.add_argument('bag')
    q.add_argument('--json', action='store_true')
    q.add_argument('--params',
                   help='parameter file giving the vehicle (for bags from ros2 bag record)')
    q.set_defaults(func=cmd_metrics)

    q = sub.add_parser('recover', help='rewrite the good chunks of a killed or damaged bag')
    q.add_argument('bag', help='bag directory, .mcap file, or the target of a killed run')
    q.add_argument('--out', help='new bag (default: the killed run\'s target, else '
                                 'BAG_recovered)')
    q.add_argument('--force', action='store_true', help='replace an existing bag at --out')
    q.set_defaults(func=cmd_recover)
    return p


def _warning_line(message, category, filename, lineno, file=None, line=None):
    """Python warnings as one line on stderr, naming the category."""
    text = ' '.join(str(message).split())[:300]
    print(f'halfcar: warning: {text} ({category.__name__})', file=file or sys.stderr)


def _error(text: str) -> None:
    print(f'halfcar: error: {" ".join(str(text).split())[:400]}', file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``halfcar`` console script: every outcome an exit status.

    HALFCAR_DEBUG=1 lets an unexpected exception show its traceback.
    """
    old_show = warnings.showwarning
    warnings.showwarning = _warning_line
    try:
        parser = build_parser()
        try:
            import argcomplete
        except ImportError:  # completion is a convenience, not a requirement
            pass
        else:
            argcomplete.autocomplete(parser)
        args = parser.parse_args(argv)
        return args.func(args)
    except (CliError, ParameterError, ValueError) as err:
        _error(err)
        return EXIT_BAD_INPUT
    except RunFailed as err:
        _error(err)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print('halfcar: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as err:
        where = f'{config.path_text(err.filename)}: ' if err.filename else ''
        _error(f'{where}{err.strerror or err}')
        return EXIT_FAILED
    except (MemoryError, RecursionError) as err:
        _error(f'out of {"memory" if isinstance(err, MemoryError) else "stack"} '
               '(the input is too large)')
        return EXIT_FAILED
    except Exception as err:
        if os.environ.get('HALFCAR_DEBUG') == '1':
            raise
        _error(f'internal error (a bug; HALFCAR_DEBUG=1 shows where): '
               f'{type(err).__name__}: {err}')
        return EXIT_FAILED
    finally:
        warnings.showwarning = old_show


QUICK_EXIT_COMMANDS = ('run', 'metrics', 'replay', 'recover')
"""Commands after which the console script leaves by ``os._exit`` (`entry`)."""


def entry() -> None:
    """The ``halfcar`` console script: `main`, then the exit.

    Tearing the interpreter down after a run (numba's and LLVM's objects, the
    modules) costs 0.3-0.6 s of a 2 s command.  After the commands of
    `QUICK_EXIT_COMMANDS`, which have closed their bags and files and stopped
    their threads by the time `main` returns, the process flushes its output
    and leaves with ``os._exit``; with any other thread alive, or under
    coverage, it exits normally.
    """
    status = main()
    try:
        command = next((a for a in sys.argv[1:] if not a.startswith('-')), None)
        if (command in QUICK_EXIT_COMMANDS and threading.active_count() == 1
                and 'coverage' not in sys.modules):
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(status)
    except KeyboardInterrupt:  # Ctrl-C after the command's own handling: its status stands
        pass
    sys.exit(status)


def _end_of_loading() -> None:
    """Give SIGINT back its handler; one that came while loading ends the program now.

    The collector comes back on, with the loaded modules' objects frozen (``gc.freeze``):
    later collections do not walk them again.
    """
    gc.freeze()
    gc.enable()
    if _previous_sigint is not None:
        signal.signal(signal.SIGINT, _previous_sigint)
    if _sigint_while_loading.seen:
        sys.stderr.write('halfcar: interrupted\n')
        raise SystemExit(130)


_end_of_loading()

if __name__ == '__main__':
    entry()
