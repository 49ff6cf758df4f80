"""``halfcar``: run, compare, replay and measure the half-car without ROS (SPEC section 5)."""

from __future__ import annotations

import argparse
import json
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


class Progress:
    """Wraps a recorder, printing the share done on stderr for runs longer than a few seconds."""

    def __init__(self, recorder, duration: float, label: str, stream=sys.stderr):
        self.recorder = recorder
        self.duration = duration
        self.label = label
        self.stream = stream
        self.next_report = time.monotonic() + 2.0

    def record(self, t, *rest):
        self.recorder.record(t, *rest)
        now = time.monotonic()
        if now >= self.next_report:
            self.next_report = now + 2.0
            print(f'{self.label}: {100.0 * t / self.duration:3.0f} %', file=self.stream, flush=True)


def record_run(spec: RunSpec, bag: Path, quiet: bool = False, should_stop=None):
    """Run `spec`, record it to `bag`; returns (metrics, stats)."""
    from .bagio import BagRecorder
    from .scenarios import simulate

    prepare_bag_dir(bag)
    with BagRecorder(bag, custom_data=run_metadata(spec)) as recorder:
        target = recorder if quiet else Progress(recorder, spec.resolved_duration(), bag.name)
        _, stats = simulate(spec, recorder=target, should_stop=should_stop)
    return bag_metrics(bag), stats


def bag_metrics(bag: Path, params_file=None) -> dict[str, Any]:
    """Metrics of a bag, judged with the vehicle and window stored in it (or the defaults).

    A bag from ``ros2 bag record`` has no halfcar metadata: `params_file` (the file
    run_graph.sh writes) gives the vehicle, the road preset and so its window.
    """
    from halfcar_plant.model import VehicleParams

    try:
        from .bagio import read_bag, read_metadata
    except ImportError as err:
        missing = (err.name or '?').split('.')[0]
        raise CliError(f'reading bags needs the bag libraries ({missing} is missing): '
                       'pip install rosbags mcap mcap-ros2-support') from None
    from .metrics import compute_metrics

    meta = read_metadata(bag) or {}
    names = [s.name for s in PLANT_PARAMETERS]
    plant = json.loads(meta.get('halfcar.plant_parameters', '{}'))
    steady = json.loads(meta.get('halfcar.steady_state_from', 'null'))
    road = meta.get('halfcar.road')
    if params_file:
        given = config.load_params_file(params_file)
        plant.update(config.overrides_for('plant_node', given, accepted=names))
        plant = {k: v for k, v in plant.items() if k in names}
        if road is None:
            road = config.overrides_for('road_node', given).get('profile')
            if road in PRESETS:
                steady = PRESETS[road].steady_state_from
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
    with StopFlag() as stop:
        metrics, stats = record_run(spec, bag, quiet=args.quiet, should_stop=stop)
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
                             figures=not args.no_figures)
    print(f'wrote {out}/metrics.md, {out}/metrics.csv and {out}/figures/')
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
    with StopFlag() as stop:
        metrics, rejected = replay_closed_loop(bag, args.controller, sources, out,
                                               should_stop=stop)
    if rejected:
        print(f'rejected {rejected} non-finite road/profile samples of {bag} (held the previous '
              'one)', file=sys.stderr)
    print(f'bag: {out}')
    print(format_metrics(metrics))
    return 0


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message):
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    controllers = list(registry.CONTROLLERS)
    roads = list(PRESETS)
    p = Parser(prog='halfcar', description='Half-car active suspension: '
                                'embedded graph, bags and metrics (no ROS needed).')
    sub = p.add_subparsers(dest='command', required=True)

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
    add_params(q)
    q.set_defaults(func=cmd_replay)

    q = sub.add_parser('metrics', help='the metrics of any bag with the SPEC topics')
    q.add_argument('bag')
    q.add_argument('--json', action='store_true')
    q.add_argument('--params',
                   help='parameter file giving the vehicle (for bags from ros2 bag record)')
    q.set_defaults(func=cmd_metrics)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``halfcar`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (CliError, ParameterError, ValueError) as err:
        print(f'halfcar: error: {err}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0


if __name__ == '__main__':
    sys.exit(main())
