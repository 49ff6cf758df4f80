# PYTHON_ARGCOMPLETE_OK
"""``halfcar``: run, compare, replay and measure the half-car without ROS (SPEC section 5).

The parser and the entry point; the commands are `cli.commands`.  Every
error is one line on stderr; exit statuses are those of `run.outcome`
(docs/cli.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import warnings
from typing import Sequence

from halfcar_bags.target import BagWriteError
from halfcar_controller import registry
from halfcar_plant.parameters import ParameterError

from halfcar_bringup.cli import end_of_loading, fields_cmd, tune_cmd
from halfcar_bringup.cli.commands import (CliError, add_study_options, cmd_compare, cmd_metrics,
                                          cmd_recover, cmd_regress, cmd_replay, cmd_run,
                                          cmd_sweep)
from halfcar_bringup.cli.streams import outlive_readers
from halfcar_bringup.cli.suite_command import cmd_frontier, cmd_suite
from halfcar_bringup.report import figure_child
from halfcar_bringup.report.live import DEFAULT_PORT
from halfcar_bringup.run import param_files
from halfcar_bringup.run.outcome import EXIT_BAD_INPUT, EXIT_FAILED, RunFailed
from halfcar_bringup.run.presets import PRESETS

DEFAULT_OUT = 'bags'
REGRESS_TOLERANCE = 1e-6
"""regress's default tolerance [N]: far above the rounding a numpy, BLAS or CPU change brings
(1e-11 N), below what a 1 % change of a gain does (5.6e-5 N at the least; docs/cli.md)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message):
        print(f'{self.prog}: error: {" ".join(message.split())[:300]}', file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def version() -> str:
    """The installed halfcar_bringup version."""
    from importlib.metadata import PackageNotFoundError  # 40 ms: only --version needs it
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


def newtons(text: str) -> float:
    """A finite force >= 0 [N] (argparse type), else one line naming the allowed range."""
    try:
        value = float(text)
    except ValueError:
        value = float('nan')
    if not 0.0 <= value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text!r} is not allowed: expected a finite number '
                                         'of newtons >= 0')
    return value


def port_number(text: str) -> int:
    """A TCP port 0 to 65535 (argparse type); 0 picks a free one."""
    if not text.isdigit() or not 0 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f'{text!r} is not allowed: expected a TCP port 0 to '
                                         '65535 (0: any free port)')
    return int(text)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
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

    def add_tolerance(q, where='', default=0.0):
        q.add_argument('--tolerance', type=newtons, default=default, metavar='N',
                       help=f'{where}force difference [N] of one step and wheel beyond which '
                            f'the replay fails, exit status 1 (default {default:g}'
                            + (': any difference)' if default == 0 else ')'))
        q.add_argument('--rms-tolerance', type=newtons, metavar='N',
                       help=f'{where}also fail when a wheel\'s RMS force difference over the '
                            'run is beyond N [N] (default: not checked)')

    q = sub.add_parser('run', help='run the embedded graph once and record a bag')
    q.add_argument('--controller', required=True, choices=controllers)
    where = q.add_mutually_exclusive_group(required=True)
    where.add_argument('--road', choices=roads)
    where.add_argument('--case', metavar='NAME',
                       help='a case of the benchmark suite (halfcar suite --list): its road, '
                            'car, duration and window, as its row of suite.csv')
    q.add_argument('--suite', metavar='FILE', help='with --case: the suite file (default: the '
                   'shipped halfcar-suite-v1)')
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
    q.add_argument('--controllers', nargs='+', default=controllers,
                   metavar='CONTROLLER', choices=controllers)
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
    add_tolerance(q, '--open-loop: ')
    q.add_argument('--json', action='store_true', help='print the report or metrics as JSON')
    q.add_argument('--out', default=DEFAULT_OUT)
    q.add_argument('--force', action='store_true', help='replace an existing bag')
    q.add_argument('--quiet', action='store_true', help='no progress lines')
    add_live(q)
    add_params(q)
    q.set_defaults(func=cmd_replay)

    q = sub.add_parser('regress', help='every bag under DIR replayed open loop: a CI gate '
                       '(exit 1 when a bag is beyond tolerance)')
    q.add_argument('dir', metavar='DIR', help='folder of bags (searched recursively)')
    q.add_argument('--controller', choices=controllers,
                   help='replay every bag with this controller (default: the one each bag '
                        'names; required for bags of ros2 bag record)')
    add_tolerance(q, default=REGRESS_TOLERANCE)
    q.add_argument('--junit', metavar='FILE', help='also write the results as JUnit XML')
    q.add_argument('--json', action='store_true', help='print the results as JSON')
    q.add_argument('--update', action='store_true',
                   help='regenerate the bags of halfcar run under DIR with today\'s '
                        'controllers, saying what changed')
    add_params(q)
    q.set_defaults(func=cmd_regress)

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
    q.add_argument('--bags', action='store_true', help='also record a bag per run (slow)')
    add_study_options(q, 'study')
    add_params(q)
    q.set_defaults(func=cmd_sweep)

    q = sub.add_parser('suite', help='the frozen benchmark suite: leaderboard, frequency '
                       'responses, every limit checked')
    q.add_argument('--controllers', nargs='+', metavar='CONTROLLER', choices=controllers,
                   help='default: passive pid ipid mfaflc (passive is always added: the '
                        'leaderboard is against it)')
    q.add_argument('--family', action='append', metavar='FAMILY',
                   help='only the cases of this family (repeatable; see --list)')
    q.add_argument('--case', action='append', metavar='NAME',
                   help='only this case (repeatable; see --list)')
    q.add_argument('--file', metavar='YAML', help='another suite file (default: the shipped '
                   'halfcar-suite-v1)')
    q.add_argument('--list', action='store_true', help='list the cases and exit')
    q.add_argument('--out', default='suite', help='directory for suite.csv, suite.md, '
                   'suite.json, report.html, figures (default: suite)')
    add_study_options(q, 'suite')
    add_params(q)
    q.set_defaults(func=cmd_suite)

    q = sub.add_parser('frontier', help='comfort against road holding and travel: each '
                       "controller's main gain swept on one suite case")
    q.add_argument('--controllers', nargs='+', metavar='CONTROLLER', choices=controllers,
                   help='default: every controller (passive is always added)')
    q.add_argument('--case', default='iso_C_15mps', metavar='NAME',
                   help='the suite case (default iso_C_15mps: ISO 8608 class C, 15 m/s, 600 s)')
    q.add_argument('--file', metavar='YAML', help='another suite file')
    q.add_argument('--out', default='frontier', help='directory (default: frontier)')
    add_study_options(q, 'frontier')
    add_params(q)
    q.set_defaults(func=cmd_frontier)

    tune_cmd.add_parser(sub, controllers, add_params)

    q = sub.add_parser('metrics', help='the metrics of any bag with the SPEC topics')
    q.add_argument('bag')
    q.add_argument('--json', action='store_true')
    q.add_argument('--params',
                   help='parameter file giving the vehicle (for bags from ros2 bag record)')
    q.set_defaults(func=cmd_metrics)

    fields_cmd.add_parser(sub)

    q = sub.add_parser('recover', help='rewrite the good chunks of a killed or damaged bag')
    q.add_argument('bag', help='bag directory, .mcap file, or the target of a killed run')
    q.add_argument('--out', help='new bag (default: the killed run\'s target, else '
                                 'BAG_recovered)')
    q.add_argument('--force', action='store_true', help='replace an existing bag at --out')
    q.set_defaults(func=cmd_recover)
    return p


def refuse_undecodable(argv: Sequence[str]) -> None:
    """Refuse (one `CliError` line) an argument that is not UTF-8 text, before anything runs.

    Linux allows any bytes in a file name, and Python hands them over as lone
    surrogates; halfcar writes its paths and values into UTF-8 files (the command line
    in summary.md and report.html, metadata.yaml, the parameter file of a run), where
    such a byte has no faithful spelling, so the name is refused rather than mangled.
    """
    for i, arg in enumerate(argv):
        try:
            arg.encode('utf-8')
        except UnicodeEncodeError as err:
            flag, value = 'argument', arg
            if arg.startswith('--') and '=' in arg:
                flag, value = arg.split('=', 1)
            elif i and argv[i - 1].startswith('-'):
                flag = argv[i - 1]
            shown = os.fsencode(value).decode('utf-8', 'backslashreplace')
            byte = os.fsencode(arg[err.start:err.end])[:1].hex()
            raise CliError(f'{flag} {param_files.path_text(shown)}: not UTF-8 text (byte '
                           f'0x{byte}): halfcar writes its paths into UTF-8 files (metadata.yaml, '
                           'summary.md, report.html); give a UTF-8 name') from None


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
        if '_ARGCOMPLETE' in os.environ:   # a shell's completion asking: else nothing to do
            try:
                import argcomplete
            except ImportError:  # completion is a convenience, not a requirement
                pass
            else:
                argcomplete.autocomplete(parser)
        refuse_undecodable(sys.argv[1:] if argv is None else list(argv))
        args = parser.parse_args(argv)
        return args.func(args)
    except BagWriteError as err:  # the run had begun: a full disk is a failed run
        _error(err)
        return EXIT_FAILED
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
        where = f'{param_files.path_text(err.filename)}: ' if err.filename else ''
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


QUICK_EXIT_COMMANDS = ('run', 'metrics', 'replay', 'recover', 'regress', 'sweep')
"""Commands after which the console script leaves by ``os._exit`` (`entry`)."""


def entry() -> None:
    """The ``halfcar`` console script: `main`, then the exit.

    Its stdout and stderr outlive their readers (`cli.streams`: a broken pipe is
    /dev/null from then on, and the command goes on).

    Tearing the interpreter down after a run (numba's and LLVM's objects, the
    modules) costs 0.3-0.6 s of a 2 s command.  After the commands of
    `QUICK_EXIT_COMMANDS`, which have closed their bags and files and stopped
    their threads by the time `main` returns, the process flushes its output
    and leaves with ``os._exit``; with any other thread alive, or under
    coverage, it exits normally.
    """
    outlive_readers()
    try:
        status = main()
    finally:
        figure_child.discard()   # one `cli.launch` started that no command took
    try:
        command = next((a for a in sys.argv[1:] if not a.startswith('-')), None)
        if (command in QUICK_EXIT_COMMANDS and threading.active_count() == 1
                and 'coverage' not in sys.modules):
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError, AttributeError):  # a stream gone or replaced
                    pass
            os._exit(status)
    except KeyboardInterrupt:  # Ctrl-C after the command's own handling: its status stands
        pass
    sys.exit(status)


end_of_loading()

if __name__ == '__main__':
    entry()
