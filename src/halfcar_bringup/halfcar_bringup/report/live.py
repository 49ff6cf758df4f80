"""``halfcar run --live``: the running graph served over the Foxglove WebSocket protocol.

`LiveView` is a sink of the embedded graph (``write_block`` and the per-step
``record``). It advertises the seven recorded topics (SPEC section 2) with
their ``ros2msg`` schemas, serialises each sample to the CDR payload that the
bag holds for it (through the same rosbags typestore, header stamp = sim
time), and paces the run to `rate` times real time. Only topics a client has
subscribed to are serialised, so an idle server costs little more than the
pacing. The server listens on loopback only.
"""

from __future__ import annotations

import functools
import struct
import sys
import time
from typing import Callable

import numpy as np

from halfcar_plant.rundata import RunData
from halfcar_plant.topics import ACCEL_FRAME_ID, FIELDS, TOPICS

HOST = '127.0.0.1'
DEFAULT_PORT = 8765
BACKLOG = 1 << 16
"""Messages buffered per client before the oldest is dropped (64 s of one topic at 1 kHz)."""

MAX_LAG = 0.25
"""Lag behind the pace [s] after which the pace restarts from the current sample."""

@functools.lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def schema_text(msgtype: str) -> str:
    """The full ``ros2msg`` definition of `msgtype`, dependencies included (as in the bags)."""
    return _typestore().generate_msgdef(msgtype, ros_version=2)[0]


class _Encoder:
    """CDR bytes of one topic's sample: a template from the rosbags serialiser, refilled.

    The message is serialised once through the rosbags typestore with marker
    values; the stamp and each array of doubles are then located in those
    bytes, so `encode` only copies the template and packs the varying fields
    (about 100 times cheaper than serialising). `reference` is the rosbags path
    itself, which the tests compare with.
    """

    _SEC, _NSEC = 0x5AA5A55A, 0x3A5A5A5A

    def __init__(self, rel: str):
        self.rel = rel
        self.msgtype = TOPICS[rel]
        if rel == 'body/accel':
            self.names: tuple[str, ...] = ()
            self.fields: tuple[tuple[str, str], ...] = (('z', 'heave_acc'), ('y', 'pitch_acc'))
            width = 1
        else:
            self.names = FIELDS[rel].names
            self.fields = tuple(zip(FIELDS[rel].arrays, FIELDS[rel].sources))
            width = len(self.names)
        markers = [struct.unpack('<d', struct.pack('<Q', 0x7FF5A5A500000000 | (k << 8) | 0x5A))[0]
                   for k in range(len(self.fields) * width)]
        rows = {f: (np.reshape(markers[j * width:(j + 1) * width], -1 if width > 1 else ()),)
                for j, (_, f) in enumerate(self.fields)}
        template = self.reference(self._SEC * 10**9 + self._NSEC, rows, 0)
        self.template = template
        self.stamp_at = template.index(struct.pack('<iI', self._SEC, self._NSEC))
        self.slots = []
        for j, (_, f) in enumerate(self.fields):
            first = struct.pack('<d', markers[j * width])
            if template.count(first) != 1:
                raise AssertionError(f'{rel}: marker of {f} found {template.count(first)} times')
            self.slots.append((template.index(first), f, struct.Struct(f'<{width}d')))

    def encode(self, ns: int, rows: dict, i: int) -> bytes:
        """The CDR payload of sample `i` of `rows` (RunData fields), stamped `ns`."""
        buf = bytearray(self.template)
        struct.pack_into('<iI', buf, self.stamp_at, *divmod(ns, 1_000_000_000))
        for offset, field, packer in self.slots:
            packer.pack_into(buf, offset, *np.ravel(rows[field][i]).tolist())
        return bytes(buf)

    def reference(self, ns: int, rows: dict, i: int) -> bytes:
        """The same payload built and serialised by the rosbags typestore (slow)."""
        ts = _typestore().types
        sec, nsec = divmod(ns, 1_000_000_000)
        header = ts['std_msgs/msg/Header'](stamp=ts['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nsec), frame_id=ACCEL_FRAME_ID if not self.names else '')
        if not self.names:
            v3 = ts['geometry_msgs/msg/Vector3']
            msg = ts['geometry_msgs/msg/AccelStamped'](header=header, accel=ts[
                'geometry_msgs/msg/Accel'](
                linear=v3(x=0.0, y=0.0, z=float(np.ravel(rows['heave_acc'][i])[0])),
                angular=v3(x=0.0, y=float(np.ravel(rows['pitch_acc'][i])[0]), z=0.0)))
        else:
            arrays = {'position': np.empty(0), 'velocity': np.empty(0), 'effort': np.empty(0)}
            for name, field in self.fields:
                arrays[name] = np.asarray(rows[field][i], dtype=float).reshape(-1)
            msg = ts['sensor_msgs/msg/JointState'](header=header, name=list(self.names),
                                                   **arrays)
        return bytes(_typestore().serialize_cdr(msg, self.msgtype))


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
                 stream=sys.stderr):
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
        print(f'live: Foxglove WebSocket on ws://{HOST}:{self.port} '
              f'({self.rate:g} x real time)', file=self.stream, flush=True)
        return self

    def close(self) -> None:
        """Unadvertise the topics and stop the server (idempotent)."""
        for ch in self.channels.values():
            ch.close()
        self.channels = {}
        if self.server is not None:
            self.server.stop()
            self.server = None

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
                print('live: waiting for a client to subscribe (Foxglove: open connection, '
                      f'ws://{HOST}:{self.port}; Ctrl-C to stop)', file=self.stream, flush=True)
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
                print(f'live: the run falls behind {self.rate:g} x real time; it goes on at the '
                      'pace it can', file=self.stream, flush=True)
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
