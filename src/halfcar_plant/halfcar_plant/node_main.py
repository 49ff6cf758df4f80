"""The Jazzy ``main()`` of every process of the graph, written once.

The shape of ros2/demos ``demo_nodes_py/topics/talker.py``: ``rclpy.init``,
make the node, spin, a KeyboardInterrupt or ExternalShutdownException is a
clean end, ``destroy_node`` and ``rclpy.try_shutdown`` in ``finally``, and an
exit status.  Two project choices on top: rclpy's signal handlers are off
(`halfcar_plant.stop`: SIGINT/SIGTERM become a `StopFlag` the loop checks
between steps, and the process asks for SIGTERM when its parent dies), and a
bad parameter is one fatal log line and exit status 2, not a traceback.
plant_node, road_node, the controller nodes and ``halfcar_composed`` (several
nodes on one loop) all run through `run_node`; `parse_node_args` gives each
executable its ``--help`` (answered before rclpy starts), `node_options` the
remapping that keeps a graph's clock in its namespace.
"""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
import yaml

from halfcar_plant.param_keys import key_matches
from halfcar_plant.stop import StopFlag, stop_with_parent

EXIT_BAD_PARAMETER = 2
"""Exit status of a process whose parameters were refused at start-up."""

CLOCK_REMAP = ('--ros-args', '-r', '/clock:=clock')
"""Node arguments of every node of the graph: rclpy's time source (``use_sim_time``)
listens to the clock of the node's namespace, the one its plant publishes (``clock``,
relative): N graphs in N namespaces share a domain without sharing a clock."""

ROS_USAGE = ('ROS arguments follow --ros-args, e.g. --ros-args -r __ns:=/halfcar '
             '--params-file FILE (keys /halfcar/NODE: or /**:) -p NAME:=VALUE.')


def params_files(argv) -> list[str]:
    """The ``--params-file`` arguments of the ROS part of `argv`."""
    files, ros = [], False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            ros = True
        elif arg == '--':
            ros = False
        elif ros and arg == '--params-file' and i + 1 < len(argv):
            files.append(argv[i + 1])
    return files


def warn_unmatched_params(node, argv) -> None:
    """Warn once per file whose keys match no node of this name and namespace (its values
    would be silently ignored, e.g. keys ``/halfcar/...`` for a node in ``/car2``)."""
    fq = node.get_fully_qualified_name()
    for path in params_files(argv):
        try:
            with open(os.path.expanduser(path)) as fh:
                keys = list(yaml.safe_load(fh) or {})
        except (OSError, yaml.YAMLError, TypeError):
            continue   # rcl has already refused an unreadable file
        if keys and not any(key_matches(str(k), fq) for k in keys):
            node.get_logger().warning(
                f'parameter file {path}: none of its keys ({", ".join(map(str, keys[:4]))}'
                f'{", ..." if len(keys) > 4 else ""}) matches {fq}: its values are not applied '
                f'(key them {fq}: or /**:)')


def graph_mode(node, argv) -> str:
    """``lockstep`` or ``realtime``: the node's own ``mode`` parameter (plant, road), else
    the plant's in the node's parameter files (a controller has no mode of its own)."""
    own = getattr(getattr(node, 'params', None), 'values', {}).get('mode')
    if own is not None:
        return own
    plant = node.get_namespace().rstrip('/') + '/plant_node'
    mode = 'lockstep'
    for path in params_files(argv):
        try:
            with open(os.path.expanduser(path)) as fh:
                doc = yaml.safe_load(fh) or {}
        except (OSError, yaml.YAMLError):
            continue
        for key, entry in doc.items() if isinstance(doc, dict) else ():
            if key_matches(str(key), plant) and isinstance(entry, dict):
                mode = (entry.get('ros__parameters') or {}).get('mode', mode)
    return mode


def ask_realtime(priority: int, logger) -> None:
    """SCHED_FIFO at `priority` for this thread (the node's loop), or one line saying why not."""
    if os.sched_getscheduler(0) == os.SCHED_FIFO:
        return   # started under chrt -f (run_graph.sh, the launch file)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        logger.info(f'realtime: SCHED_FIFO priority {priority}')
    except (PermissionError, OSError) as exc:
        logger.warning(f'realtime without SCHED_FIFO ({exc.strerror or exc}): normal priority, '
                       'so ticks run late whenever other processes take the cores; allow it '
                       '(root, CAP_SYS_NICE, or an rtprio limit in /etc/security/limits.conf)')


def node_options() -> dict:
    """Keyword arguments of every graph node's ``Node.__init__`` (`CLOCK_REMAP`)."""
    return {'cli_args': list(CLOCK_REMAP)}


def parse_node_args(prog: str, description: str, args=None, flags=(), specs=()):
    """The executable's own options (`flags`: ``(option, help)`` pairs of store_true flags),
    parsed from the command line without its ROS arguments; ``--help`` lists them and the
    node's parameters (`specs`: ParamSpecs), then exits 0 before anything starts."""
    epilog = [ROS_USAGE]
    if specs:
        epilog.append('\nparameters (ros2 param describe shows the same):')
        for spec in specs:
            epilog.append(f'  {spec.name} = {spec.default!r}: {spec.allowed()}')
            epilog += textwrap.wrap(spec.description, 88, initial_indent=' ' * 6,
                                    subsequent_indent=' ' * 6)
    parser = argparse.ArgumentParser(prog=prog, description=description,
                                     epilog='\n'.join(epilog),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    for option, text in flags:
        parser.add_argument(option, action='store_true', help=text)
    argv = list(sys.argv if args is None else args)
    return parser.parse_args(remove_ros_args(args=argv)[1:])


def run_node(name: str, makers: Sequence[Callable], serve: Callable, args=None) -> int:
    """Make the nodes, serve them until they end or a signal stops them; the exit status.

    Parameters
    ----------
    name : str
        Logger name of the fatal line when a node refuses its parameters.
    makers : sequence of callables
        Each returns one node (rclpy ``Node``); the nodes share one context and one loop.
        A ``ValueError`` (`ParameterError` included) from one is a bad parameter: the nodes
        made so far are destroyed and the status is `EXIT_BAD_PARAMETER`.
    serve : callable
        ``serve(nodes, stop)`` runs the loop until done or ``stop()`` and returns the exit
        status (`lean_loop.serve`, `plant_node.serve_plant`).
    args : list of str or None
        Command line for ``rclpy.init`` (None: ``sys.argv``).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    with StopFlag() as stop:
        stop_with_parent()
        nodes = []
        try:
            for make in makers:
                nodes.append(make())
                argv = list(sys.argv if args is None else args)
                warn_unmatched_params(nodes[-1], argv)
                priority = getattr(nodes[-1], 'REALTIME_PRIORITY', None)
                if priority and graph_mode(nodes[-1], argv) == 'realtime':
                    ask_realtime(priority, nodes[-1].get_logger())
        except ValueError as exc:
            get_logger(name).fatal(str(exc))
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
            return EXIT_BAD_PARAMETER
        status = 0
        try:
            status = serve(nodes, stop)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
    return status
