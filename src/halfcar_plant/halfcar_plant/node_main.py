"""The Jazzy ``main()`` of every process of the graph, written once.

The shape of ros2/demos ``demo_nodes_py/topics/talker.py``: ``rclpy.init``,
make the node, spin, a KeyboardInterrupt or ExternalShutdownException is a
clean end, ``destroy_node`` and ``rclpy.try_shutdown`` in ``finally``, and an
exit status.  Two project choices on top: rclpy's signal handlers are off
(`halfcar_plant.stop`: SIGINT/SIGTERM become a `StopFlag` the loop checks
between steps, and the process asks for SIGTERM when its parent dies), and a
bad parameter is one fatal log line and exit status 2, not a traceback.
plant_node, road_node, the controller nodes and ``halfcar_composed`` (several
nodes on one loop) all run through `run_node`.
"""

from __future__ import annotations

from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions

from halfcar_plant.stop import StopFlag, stop_with_parent

EXIT_BAD_PARAMETER = 2
"""Exit status of a process whose parameters were refused at start-up."""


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
