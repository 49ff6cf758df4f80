"""``halfcar run --live``: the running graph served over the Foxglove WebSocket protocol.

`LiveView` is a sink of the embedded graph (``write_block`` and the per-step
``record``). It advertises the seven recorded topics (SPEC section 2) with
their ``ros2msg`` schemas (the bag's definitions), encodes each sample to the
CDR payload that the bag holds for it (the bag's `WireLayout` of the topic,
header stamp = sim time), and paces the run to `rate` times real time. Only
topics a client has subscribed to are encoded, so an idle server costs little
more than the pacing. The server listens on loopback only.

A client that stops reading never holds the command: the SDK drops its oldest
messages once `BACKLOG` wait for it (memory stays bounded), and `close` gives
the server `STOP_GRACE` seconds to say goodbye before it shuts the sockets of
the clients it could not reach (`_drop_connections`; the SDK's own ``stop``
waits for ever to send a Close frame into a full socket, and offers neither a
timeout nor a way to remove a client). The SDK's log lines become
``halfcar: warning: live: ... (foxglove)`` (`_SdkLog`).
"""

from __future__ import annotations

import logging
import os
import socket
import stat
import sys
import threading
import time
from typing import Callable

import numpy as np

from halfcar_bags.messages import definition, serialize, wire_layout
from halfcar_plant.rundata import RunData
from halfcar_plant.topics import FIELDS, TOPICS

HOST = '127.0.0.1'
DEFAULT_PORT = 8765
BACKLOG = 1 << 16
"""Messages buffered per client before the oldest is dropped (64 s of one topic at 1 kHz)."""

MAX_LAG = 0.25
"""Lag behind the pace [s] after which the pace restarts from the current sample."""

STOP_GRACE = 1.0
"""Seconds the server has to close its connections before those still open are shut."""

STOP_LIMIT = 2.0
"""Seconds more after which `LiveView.close` leaves a server that has not stopped to the exit."""

SDK_LOG_LINES = 20
"""The SDK's warnings shown per process; one line then says that more are not shown."""


class _SdkLog(logging.Handler):
    """The foxglove SDK's log records (WARNING and above) as one ``halfcar: warning:`` line."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.shown = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.shown += 1
        if self.shown > SDK_LOG_LINES + 1:
            return
        text = ' '.join(record.getMessage().split())[:300]
        if self.shown > SDK_LOG_LINES:
            text = f'further warnings of the Foxglove SDK are not shown ({SDK_LOG_LINES} were)'
        try:
            print(f'halfcar: warning: live: {text} (foxglove)', file=sys.stderr, flush=True)
        except (OSError, ValueError):  # stderr gone: nothing to tell it to
            pass


def _route_sdk_logs() -> None:
    """Send the SDK's logger (``foxglove`` and below) to `_SdkLog`, once per process."""
    logger = logging.getLogger('foxglove')
    if not any(isinstance(h, _SdkLog) for h in logger.handlers):
        logger.addHandler(_SdkLog())
        logger.setLevel(logging.WARNING)
        logger.propagate = False


def _drop_connections(port: int) -> int:
    """Shut (both ways) this process's TCP connections accepted on `port`; returns how many.

    The SDK keeps its sockets to itself; they are found among the process's open files
    (Linux ``/proc/self/fd``; elsewhere none is found). A shut socket fails the SDK's
    pending write, which ends that client's task.
    """
    try:
        names = os.listdir('/proc/self/fd')
    except OSError:
        return 0
    dropped = 0
    for name in names:
        try:
            fd = int(name)
            if not stat.S_ISSOCK(os.fstat(fd).st_mode):
                continue
            sock = socket.socket(fileno=os.dup(fd))
        except (ValueError, OSError):
            continue
        with sock:   # closes the duplicate only
            try:
                if sock.type != socket.SOCK_STREAM or sock.getsockname()[1] != port:
                    continue
                sock.getpeername()             # a connection, not the listening socket
                sock.shutdown(socket.SHUT_RDWR)
                dropped += 1
            except (OSError, IndexError, TypeError):
                continue
    return dropped


def schema_text(msgtype: str) -> str:
    """The full ``ros2msg`` definition of `msgtype`, dependencies included (as in the bags)."""
    return definition(msgtype)[0]


class _Encoder:
    """CDR bytes of one topic's sample, laid out as the bag holds them.

    `encode` fills the topic's `WireLayout` (``halfcar_bags.messages.wire_layout``:
    one ``struct.pack``, about 100 times cheaper than serialising); `reference` is
    rosbags' serialiser itself (``halfcar_bags.messages.serialize``), which the tests
    compare with. `rows` maps RunData field names to per-sample values.
    """

    def __init__(self, rel: str):
        self.rel = rel
        self.msgtype = TOPICS[rel]
        self.sources = FIELDS[rel].sources
        self.wire = wire_layout(rel)

    def values(self, rows: dict, i: int) -> list[float]:
        """Sample `i` of `rows` as the topic's values, in payload order."""
        out: list[float] = []
        for field in self.sources:
            v = rows[field][i]
            if isinstance(v, float):  # numpy float64 too
                out.append(v)
            elif isinstance(v, np.ndarray) and v.ndim == 1:
                out += v.tolist()
            else:  # lists, scalars of other types, arrays of another shape
                out += np.ravel(v).tolist()
        return out

    def encode(self, ns: int, rows: dict, i: int) -> bytes:
        """The CDR payload of sample `i` of `rows`, stamped `ns`."""
        return self.wire.encode(ns, self.values(rows, i))

    def reference(self, ns: int, rows: dict, i: int) -> bytes:
        """The same payload built and serialised by the rosbags typestore (slow)."""
        return serialize(self.rel, ns, self.values(rows, i))


class LiveView:
    """Serve the run on ``ws://127.0.0.1:PORT`` while pacing it to `rate` x real time.

    Parameters
    ----------
    port : int
        TCP port on 127.0.0.1; 0 picks a free one (see `port` after `start`).
    rate : float
        Simulated seconds per wall-clock second (1 = real time).
    namespace : str
        Topic prefix, as in the bag (``/halfcar``).
    wait : bool
        Hold the first sample until a client subscribes (so a viewer sees the
        run from t = 0).
    should_stop : callable, optional
        Polled while waiting or pacing: Ctrl-C ends both at once.
    """

    def __init__(self, port: int = DEFAULT_PORT, rate: float = 1.0, namespace: str = '/halfcar',
                 wait: bool = True, should_stop: Callable[[], bool] | None = None,
                 stream=None):
        if not rate > 0:
            raise ValueError(f'--rate {rate} is not allowed: expected a number > 0')
        if not 0 <= port <= 65535:
            raise ValueError(f'--live {port} is not allowed: expected a TCP port 0 to 65535')
        self.rate = float(rate)
        self.requested_port = port
        self.prefix = '/' + namespace.strip('/')
        self.wait = wait
        self.should_stop = should_stop or (lambda: False)
        self.stream = stream
        """where the ``live:`` lines go (None: sys.stderr at the time of writing)"""
        self.server = None
        self.channels: dict[str, object] = {}
        self._encoders = {rel: _Encoder(rel) for rel in TOPICS}
        self._origin: tuple[float, float] | None = None  # (sim t0 [s], wall t0 [s])
        self._next_time_broadcast = 0.0
        self.published = 0
        self.slips = 0
        """times the run fell more than MAX_LAG behind the pace (the view was slowed)"""

    @property
    def port(self) -> int:
        return self.server.port if self.server is not None else self.requested_port

    def start(self) -> 'LiveView':
        """Start the server and advertise the topics."""
        import foxglove
        from foxglove import Channel, Schema
        from foxglove.websocket import Capability

        _route_sdk_logs()
        try:
            self.server = foxglove.start_server(
                name='halfcar', host=HOST, port=self.requested_port,
                capabilities=[Capability.Time], message_backlog_size=BACKLOG)
        except Exception as err:  # the SDK raises its own error types for a busy port
            raise ValueError(f'--live {self.requested_port}: cannot listen on {HOST}: '
                             f'{err}') from None
        for rel, msgtype in TOPICS.items():
            schema = Schema(name=msgtype, encoding='ros2msg', data=schema_text(msgtype).encode())
            self.channels[rel] = Channel(f'{self.prefix}/{rel}', schema=schema,
                                         message_encoding='cdr')
        self._say(f'live: Foxglove WebSocket on ws://{HOST}:{self.port} '
                  f'({self.rate:g} x real time)')
        return self

    def _say(self, line: str) -> None:
        print(line, file=self.stream or sys.stderr, flush=True)

    def close(self) -> None:
        """Unadvertise the topics and stop the server (idempotent), in bounded time.

        The SDK's ``stop`` runs in a thread of its own, so that the main thread stays in
        Python (signals are handled) and can give up on it: after `STOP_GRACE` seconds the
        connections still open (clients that stopped reading) are shut, and after
        `STOP_LIMIT` more the server is left to the exit of the process.
        """
        for ch in self.channels.values():
            ch.close()
        self.channels = {}
        server, self.server = self.server, None
        if server is None:
            return
        port = server.port
        stopper = threading.Thread(target=server.stop, name='halfcar-live-stop', daemon=True)
        stopper.start()
        stopper.join(STOP_GRACE)
        if not stopper.is_alive():
            return
        dropped = _drop_connections(port)
        stopper.join(STOP_LIMIT)
        if dropped:
            self._say(f'live: dropped {dropped} client(s) that stopped reading (their '
                      f'connection was still full {STOP_GRACE:g} s after the run)')
        if stopper.is_alive():
            self._say(f'live: the server on port {port} did not stop within '
                      f'{STOP_GRACE + STOP_LIMIT:g} s; it ends with the process')

    def __enter__(self) -> 'LiveView':
        return self.start()

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # -- sink interface
    def write_block(self, block: RunData) -> None:
        """Publish a block of steps, each at its paced wall time."""
        rows = {name: getattr(block, name) for name in
                ('t', 'road', 'road_rate', 'heave_acc', 'pitch_acc', 'corner_pos', 'corner_vel',
                 'corner_acc', 'deflection', 'deflection_rate', 'tyre_deflection', 'tyre_load',
                 'position', 'velocity', 'force')}
        for i in range(len(block.t)):
            self._publish(float(block.t[i]), rows, i)

    def record(self, t: float, road, road_rate, out, x, u) -> None:
        """Publish one step (the per-step recorder interface of `run_graph`)."""
        x = np.asarray(x, dtype=float)
        rows = {'road': (road,), 'road_rate': (road_rate,), 'heave_acc': (out.heave_acc,),
                'pitch_acc': (out.pitch_acc,), 'corner_pos': (out.corner_pos,),
                'corner_vel': (out.corner_vel,), 'corner_acc': (out.corner_acc,),
                'deflection': (out.deflection,), 'deflection_rate': (out.deflection_rate,),
                'tyre_deflection': (out.tyre_deflection,), 'tyre_load': (out.tyre_load,),
                'position': (x[:4],), 'velocity': (x[4:],), 'force': (u,)}
        self._publish(float(t), rows, 0)

    # -- internals
    def _subscribed(self) -> bool:
        return any(ch.has_sinks() for ch in self.channels.values())

    def _sleep_until(self, wall: float) -> None:
        while not self.should_stop():
            left = wall - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(left, 0.05))

    def _publish(self, t: float, rows: dict, i: int) -> None:
        if self.server is None or self.should_stop():
            return
        if self._origin is None:
            if self.wait and not self._subscribed():
                self._say('live: waiting for a client to subscribe (Foxglove: open connection, '
                          f'ws://{HOST}:{self.port}; Ctrl-C to stop)')
                while not self._subscribed() and not self.should_stop():
                    time.sleep(0.02)
            self._origin = (t, time.monotonic())
        t0, wall0 = self._origin
        target = wall0 + (t - t0) / self.rate
        self._sleep_until(target)
        lag = time.monotonic() - target
        if lag > MAX_LAG:  # the run is slower than the pace: go on from here, never burst
            self._origin = (t0, wall0 + lag)
            if not self.slips:
                self._say(f'live: the run falls behind {self.rate:g} x real time; it goes on '
                          'at the pace it can')
            self.slips += 1
        ns = round(t * 1e9)
        for rel, ch in self.channels.items():
            if ch.has_sinks():
                ch.log(self._encoders[rel].encode(ns, rows, i), log_time=ns)
                self.published += 1
        now = time.monotonic()
        if now >= self._next_time_broadcast:
            self._next_time_broadcast = now + 0.05
            self.server.broadcast_time(ns)
