"""``/diagnostics`` of the graph's nodes: one ``DiagnosticStatus`` per node, about once a second.

The standard channel (diagnostic_msgs/DiagnosticArray on the absolute
``/diagnostics``, what ``diagnostic_aggregator``, ``ros2 topic echo`` and
Foxglove's diagnostics panels read).  Several graphs of a domain share it:
a status is named by the node's fully qualified name (``/car2/plant_node``).
A node gives `Diagnostics` a function returning ``(level, message, values)``;
the values are the node's live counters (lateness, held and stale ticks,
watchdog state, rejected messages, compiled or not), the same numbers the
end-of-run report prints.  The loops call `poll_diagnostics` between messages
(no executor timer: `LeanLoop` serves none), and every node publishes a
last status when it stops, so a recorded bag ends with the final counts.
"""

from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from halfcar_plant import jit

PERIOD = 1.0
"""Wall seconds between two statuses of a node."""

TOPIC = '/diagnostics'

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

Status = Callable[[], tuple[int, str, dict]]


class Diagnostics:
    """The ``/diagnostics`` publisher of one node and its period.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose status this is.
    status : callable
        ``status() -> (level, message, values)``: `OK`/`WARN`/`ERROR`, one line, and
        ``{key: value}`` (values shown with ``str``).
    stamp_ns : callable or None
        The header stamp [ns]; None: the node's clock (sim time where ``use_sim_time``).
    """

    def __init__(self, node, status: Status, stamp_ns: Callable[[], int] | None = None):
        self.node = node
        self.status = status
        self.stamp_ns = stamp_ns
        self.name = node.get_fully_qualified_name()
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, 10)
        self.next_at = 0.0
        self.published = 0

    def poll(self, now: float) -> None:
        """Publish when the period has passed (`now`: monotonic wall seconds)."""
        if now >= self.next_at:
            self.next_at = now + PERIOD
            self.publish()

    def publish(self) -> None:
        """Publish the node's status now."""
        level, message, values = self.status()
        values = {**values, 'compiled': jit.status()}
        msg = DiagnosticArray()
        ns = (self.node.get_clock().now().nanoseconds if self.stamp_ns is None
              else self.stamp_ns())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)
        msg.status = [DiagnosticStatus(
            level=level, name=self.name, message=message, hardware_id='halfcar',
            values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])]
        self.pub.publish(msg)
        self.published += 1


def poll_diagnostics(nodes, now: float) -> None:
    """`Diagnostics.poll` of every node of `nodes` that has one (``node.diagnostics``)."""
    for node in nodes:
        diag = getattr(node, 'diagnostics', None)
        if diag is not None:
            diag.poll(now)


def publish_final(nodes) -> None:
    """A last status of every node that has one: the counts at the end of the run."""
    for node in nodes:
        diag = getattr(node, 'diagnostics', None)
        if diag is not None and node.context.ok():
            diag.publish()
