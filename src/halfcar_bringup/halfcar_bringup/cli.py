# PYTHON_ARGCOMPLETE_OK
"""``halfcar``: run, compare, replay and measure the half-car without ROS (SPEC section 5)."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from halfcar_controller import registry
from halfcar_plant.parameters import PLANT_PARAMETERS, ParameterError, resolve
from road_profile.profiles import ROAD_PARAMETERS

from . import config
from .run_config import embedded_spec, run_parameters
from .scenarios import PRESETS, RunSpec, build

DEFAULT_OUT = 'bags'


class CliError(Exception):
    """A user error: printed as one line on stderr, exit status 2."""


# -- building runs ------------------------------------------------------------------------------

def node_sources(args) -> list[dict[str, dict[str, Any]]]:
    """Per-node overrides from --params files then --set items (later wins)."""
    sources = [config.load_params_file(p) for p in (args.params or [])]
    sources.append(config.parse_set(args.set or []))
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
    spec = embedded_spec(controller, road, params)
    build(spec)  # combinations only the cores can judge
    return spec


def run_metadata(spec: RunSpec) -> dict[str, str]:
    """What a bag must carry so that ``halfcar metrics`` can judge it alone."""
    plant = resolve(PLANT_PARAMETERS, spec.plant, node='plant_node')
    scenario = spec.scenario()
    return {
        'halfcar.controller': spec.controller,
        'halfcar.road': spec.road,
        'halfcar.duration': repr(spec.resolved_duration()),
        'halfcar.plant_parameters': json.dumps(plant),
        'halfcar.road_parameters': json.dumps(resolve(ROAD_PARAMETERS, spec.road_values(),
                                                      node='road_node')),
        'halfcar.controller_parameters': json.dumps(spec.controller_params),
        'halfcar.steady_state_from': json.dumps(scenario.steady_state_from),
    }


def prepare_bag_dir(path: Path) -> None:
    """Make room for a new bag at `path`, replacing an earlier bag of the same name only."""
    if path.exists():
        if not (path / 'metadata.yaml').exists() and not any(path.glob('*.mcap')):
            raise CliError(f'{path} exists and is not a bag: refusing to overwrite it')
        shutil.rmtree(path)
    path.parent.mkdir(parents=True, exist_ok=True)


class StopFlag:
    """Turns SIGINT/SIGTERM into a clean end of the run (the bag is closed properly)."""

    def __init__(self):
        self.stopped = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped

    def __exit__(self, *exc):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        return False


def record_run(spec: RunSpec, bag: Path, quiet: bool = False, should_stop=None, live=None):
    """Run `spec`, record it to `bag` (with its Foxglove layout); returns (metrics, stats).

    `live`, a started `live.LiveView`, also serves the run as it goes.
    """
    from halfcar_plant.model import VehicleParams

    from .bagio import BagRecorder
    from .layout import write_layout
    from .progress import RunProgress
    from .scenarios import simulate
    from .sinks import Tee

    prepare_bag_dir(bag)
    with BagRecorder(bag, custom_data=run_metadata(spec)) as recorder:
        bar = None if quiet else RunProgress(spec.resolved_duration(), bag.name)
        try:
            _, stats = simulate(spec, recorder=Tee(recorder, live, bar), should_stop=should_stop)
        finally:
            if bar is not None:
                bar.close()
    write_layout(bag, vehicle=VehicleParams.from_parameters(spec.plant))
    return bag_metrics(bag), stats


def bag_metrics(bag: Path, params_file=None) -> dict[str, Any]:
    """Metrics of a bag, judged with the vehicle and window stored in it (or the defaults)."""
    from halfcar_plant.model import VehicleParams

    from .bagio import read_bag, read_metadata
    from .metrics import compute_metrics

    meta = read_metadata(bag) or {}
    plant = json.loads(meta.get('halfcar.plant_parameters', '{}'))
    if params_file:
        plant.update(config.overrides_for('plant_node', config.load_params_file(params_file),
                                          accepted=[s.name for s in PLANT_PARAMETERS]))
    steady = json.loads(meta.get('halfcar.steady_state_from', 'null'))
    road = meta.get('halfcar.road')
    run = read_bag(bag)
    if len(run) == 0:
        raise CliError(f'{bag}: no complete samples of the SPEC topics')
    return compute_metrics(run, VehicleParams.from_parameters(plant),
                           steady_state_from=steady, bump=(road == 'bump'))


def format_metrics(metrics: dict[str, Any]) -> str:
    """One ``name  value`` line per metric."""
    width = max(len(k) for k in metrics)
    lines = []
    for k, v in metrics.items():
        text = f'{v:.6g}' if isinstance(v, float) else str(v)
        lines.append(f'{k:<{width}}  {text}')
    return '\n'.join(lines)


# -- commands -----------------------------------------------------------------------------------

def cmd_run(args) -> int:
    spec = make_spec(args.controller, args.road, args.duration, node_sources(args), args.seed)
    bag = Path(args.out) / f'{args.controller}_{args.road}'
    with StopFlag() as stop, live_view(args, stop) as live:
        metrics, stats = record_run(spec, bag, quiet=args.quiet, should_stop=stop, live=live)
    if stats.interrupted:
        print(f'interrupted after {stats.steps} steps; the bag is closed and readable',
              file=sys.stderr)
    print(f'bag: {bag}')
    print(json.dumps(metrics, indent=2) if args.json else format_metrics(metrics))
    return 130 if stats.interrupted else 0


def cmd_metrics(args) -> int:
    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f'{bag}: no such bag')
    metrics = bag_metrics(bag, args.params)
    print(json.dumps(metrics, indent=2) if args.json else format_metrics(metrics))
    return 0


def live_view(args, stop):
    """The `LiveView` of ``--live`` (started), or a do-nothing context without it."""
    import contextlib

    if getattr(args, 'live', None) is None:
        if getattr(args, 'rate', None) is not None:
            raise CliError('--rate paces the live view: give --live too')
        return contextlib.nullcontext()
    from .live import LiveView

    return LiveView(args.live, rate=1.0 if args.rate is None else args.rate, should_stop=stop)


def command_line() -> str:
    """This invocation as a shell command line."""
    return 'halfcar ' + ' '.join(shlex.quote(a) for a in sys.argv[1:])


def cmd_compare(args) -> int:
    from .compare import run_comparison

    for c in args.controllers:
        registry.get(c)
    for r in args.roads:
        if r not in PRESETS:
            raise CliError(f'--roads {r!r} is not known: expected one of {", ".join(PRESETS)}')
    sources = node_sources(args)
    specs = [make_spec(c, r, None, sources) for r in args.roads for c in args.controllers]
    with StopFlag() as stop:
        out = run_comparison(specs, Path(args.out), jobs=args.jobs, should_stop=stop,
                             figures=not args.no_figures, command=command_line())
    print(f'wrote {out}/metrics.md, {out}/metrics.csv, {out}/report.html and {out}/figures/')
    return 0


def cmd_replay(args) -> int:
    from .replay import replay_closed_loop, replay_open_loop

    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f'{bag}: no such bag')
    registry.get(args.controller)
    sources = node_sources(args)
    if args.open_loop:
        report = replay_open_loop(bag, args.controller, sources)
        print(format_metrics(report))
        return 0
    out = Path(args.out) / f'{bag.name}_replay_{args.controller}'
    with StopFlag() as stop, live_view(args, stop) as live:
        metrics, rejected = replay_closed_loop(bag, args.controller, sources, out,
                                               should_stop=stop, sink=live,
                                               quiet=args.quiet)
    if rejected:
        print(f'rejected {rejected} non-finite road/profile samples of {bag} (held the previous '
              'one)', file=sys.stderr)
    print(f'bag: {out}')
    print(format_metrics(metrics))
    return 0


def cmd_sweep(args) -> int:
    from . import sweep
    from .progress import Counter
    from .report import sweep_report
    from .sweep_report import read_results, summary_markdown, write_figures

    cpus = os.cpu_count() or 1
    if args.workers is not None and not 1 <= args.workers <= cpus:
        raise CliError(f'--workers {args.workers} is not allowed: expected 1 to {cpus} '
                       '(the cores of this machine; use --scheduler for more)')
    study = sweep.Study(tuple(args.controllers), args.road, sweep.parse_grid(args.grid or []),
                        sweep.parse_seeds(args.seeds), args.duration, tuple(node_sources(args)))
    study.validate()
    out = Path(args.out)
    command = 'halfcar ' + ' '.join(shlex.quote(a) for a in sys.argv[1:])
    start = time.monotonic()
    try:
        results = sweep.run_study(study, out, workers=args.workers or cpus,
                                  scheduler=args.scheduler, resume=args.resume, bags=args.bags,
                                  progress=None if args.quiet else Counter('sweep'))
    except KeyboardInterrupt:
        print(f'interrupted: the finished runs are in {out / sweep.RESULTS}; '
              'run the same command with --resume to complete the study', file=sys.stderr)
        return 130
    wall = time.monotonic() - start
    rows = read_results(results.path)
    title = f'Sweep: {", ".join(study.controllers)} on the {study.road} road'
    (out / 'summary.md').write_text(summary_markdown(rows, title, command))
    figures = [] if args.no_figures else write_figures(rows, out / 'figures')
    sweep_report(out, rows, figures, title, command)
    steps = sum(int(r['samples']) for r in rows if r.get('samples', '').isdigit())
    print(f'{len(rows)} runs in {wall:.1f} s ({steps / max(wall, 1e-9):.3g} vehicle-steps/s): '
          f'{results.path}, {out / "summary.md"}, {out / "report.html"}' + ('' if args.no_figures
                                                     else f', {out / "figures"}/'))
    return 0


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message):
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        sys.exit(2)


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
    from .live import DEFAULT_PORT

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
    add_live(q)
    add_params(q)
    q.set_defaults(func=cmd_run)

    q = sub.add_parser('compare', help='every controller on every road: bags, tables, figures')
    q.add_argument('--roads', nargs='+', default=roads, metavar='ROAD')
    q.add_argument('--controllers', nargs='+', default=controllers, metavar='CONTROLLER')
    q.add_argument('--out', default=DEFAULT_OUT)
    q.add_argument('--jobs', type=int, default=2, help='parallel runs (default 2)')
    q.add_argument('--no-figures', action='store_true')
    add_params(q)
    q.set_defaults(func=cmd_compare)

    q = sub.add_parser('replay', help="closed loop driven by a bag's road/profile")
    q.add_argument('bag')
    q.add_argument('--controller', required=True, choices=controllers)
    q.add_argument('--open-loop', action='store_true',
                   help="feed the bag's body/corners to the controller and compare its forces")
    q.add_argument('--out', default=DEFAULT_OUT)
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
    q.add_argument('--workers', type=int, help='local worker processes (default: the cores)')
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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``halfcar`` console script."""
    parser = build_parser()
    try:
        import argcomplete
    except ImportError:  # completion is a convenience, not a requirement
        pass
    else:
        argcomplete.autocomplete(parser)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CliError, ParameterError, ValueError) as err:   # SweepError is a ValueError
        print(f'halfcar: error: {err}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0


if __name__ == '__main__':
    sys.exit(main())
