"""The node layer's rclpy helpers: the graph's QoS profile and a minimal executor
loop over rclpy's wait set: subscriptions and services only.

rclpy's ``SingleThreadedExecutor`` costs ~125 us per message it hands to a
callback (it rebuilds its wait set, makes a task per callback and runs it as a
coroutine; see docs/ros2.md), which caps a lockstep graph far below
1 kHz.  `LeanLoop` waits on a wait set of exactly the nodes' subscriptions
and services, takes *every* message ready on a subscription in one go and
calls the callback directly.  Services are served so that ``ros2 param``
works.  Timers are not served: the nodes that run on this loop have none
(the plant's wall-clock work is driven by the wait timeout).

rclpy API used (jazzy, rclpy/executors.py and wait_for_message.py):
``_rclpy.WaitSet``, ``add_subscription``/``add_service``, ``wait``,
``get_ready_entities``, ``Subscription.handle.take_message``,
``Service.handle.service_take_request`` and ``Service.send_response``.
"""

from __future__ import annotations

import gc
import time

import rclpy
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from halfcar_plant.diagnostics import poll_diagnostics, publish_final
from halfcar_plant.qos import QUEUE_DEPTH
from halfcar_plant.stop import StopFlag


def topic_qos(depth: int = QUEUE_DEPTH):
    """The rclpy ``QoSProfile`` of every topic of the graph: reliable, volatile, keep-last."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class LeanLoop:
    """Wait for and dispatch the subscriptions and services of `nodes`.

    Parameters
    ----------
    nodes : sequence of rclpy.node.Node
        Nodes of one context; their entities are collected again whenever the
        number of subscriptions or services changes.
    timings : dict or None
        When a dict, the callback body time [s] of every message is appended to
        ``timings[topic]`` (for benchmarks).
    """

    def __init__(self, nodes, timings: dict | None = None):
        self.nodes = list(nodes)
        self.context = self.nodes[0].context
        self.timings = timings
        self._key = None
        self._subs = []
        self._srvs = []
        self._wait_set = None

    def _collect(self) -> None:
        subs = [s for n in self.nodes for s in n.subscriptions]
        srvs = [s for n in self.nodes for s in n.services]
        key = (len(subs), len(srvs))
        if key == self._key:
            return
        self._key, self._subs, self._srvs = key, subs, srvs
        self._wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, len(srvs), 0, self.context.handle)

    def spin_once(self, timeout_sec: float) -> int:
        """Wait at most `timeout_sec` [s]; dispatch what is ready; return the messages taken."""
        self._collect()
        ws = self._wait_set
        ws.clear_entities()
        for sub in self._subs:
            ws.add_subscription(sub.handle)
        for srv in self._srvs:
            ws.add_service(srv.handle)
        ws.wait(max(0, int(timeout_sec * 1e9)))
        taken = 0
        ready = ws.get_ready_entities('subscription')
        if ready:
            for sub in self._subs:
                if sub.handle.pointer in ready:
                    taken += self._drain(sub)
        ready = ws.get_ready_entities('service')
        if ready:
            for srv in self._srvs:
                if srv.handle.pointer in ready:
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
                    if header is not None:
                        srv.send_response(srv.callback(request, srv.srv_type.Response()),
                                          header)
        return taken

    def _drain(self, sub) -> int:
        take, msg_type, raw, callback = sub.handle.take_message, sub.msg_type, sub.raw, sub.callback
        n = 0
        timings = None if self.timings is None else self.timings.setdefault(sub.topic_name, [])
        while True:
            info = take(msg_type, raw)
            if info is None:
                return n
            n += 1
            if timings is None:
                callback(info[0])
            else:
                start = time.perf_counter()
                callback(info[0])
                timings.append(time.perf_counter() - start)


def flush_publishers(publishers, timeout: float = 2.0) -> None:
    """``wait_for_all_acked`` on `publishers` within `timeout` [s] in total."""
    deadline = time.monotonic() + timeout
    for pub in publishers:
        left = deadline - time.monotonic()
        if left <= 0.0:
            break
        try:
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except Exception:  # noqa: BLE001 - context already shut down: nothing to flush
            break


def wait_matched(node, pub, timeout: float) -> bool:
    """Until `pub` is matched with every reader of its topic that `node`'s graph knows of, at
    most `timeout` [s]; True when it is.  A sample published before a reader has matched
    reaches it only by the middleware's repair, a heartbeat later (~0.1 s with CycloneDDS),
    and DDS does not require a volatile writer to send it at all to a reader it did not know
    when it wrote it.  Seen in CI as a realtime plant stepping on two stale commands at a
    standby's first activation, on a loaded host (the recorder had the answer in 13 ms, the
    plant 130 ms later).  A bounded wait inside a transition, as `flush_publishers` is one at
    the end, not a loop's pacing."""
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() < node.count_subscribers(pub.topic_name):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.001)
    return True


def settle_memory() -> None:
    """Move every object made at start-up out of the garbage collector's sight (``gc.freeze``).

    A full collection over rclpy's and numpy's start-up objects takes milliseconds: at 1 kHz
    that is a missed tick.  What the loop allocates per message is still collected.
    """
    gc.collect()
    gc.freeze()


def serve(nodes, stop: StopFlag) -> int:
    """Run `nodes` on one `LeanLoop` (and their ``/diagnostics``) until `stop` or the
    context's end, then publish their last status and flush their publishers; status 0."""
    loop = LeanLoop(nodes)
    settle_memory()
    while not stop() and rclpy.ok():
        loop.spin_once(0.1)
        poll_diagnostics(nodes, time.monotonic())
    if rclpy.ok():
        publish_final(nodes)
    for node in nodes:
        flush_publishers(node.publishers)
    return 0
