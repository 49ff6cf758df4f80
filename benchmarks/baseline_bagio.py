"""Frozen copy of the bag module before the split (commit ba8f79f), the baseline of bench_bags.py.

Kept verbatim below this docstring so the benchmark measures what `halfcar metrics` used to do.
"""

from __future__ import annotations

import json
import operator
import struct
import sys
import warnings
import zlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from halfcar_plant.rundata import RunData
from halfcar_plant.topics import JOINT_NAMES, STATE_JOINTS, TOPICS

if sys.version_info >= (3, 14):  # the zstd module rosbags itself uses
    from compression import zstd
else:  # pragma: no cover
    from backports import zstd

__all__ = [
    'TOPICS', 'JOINT_NAMES', 'STATE_JOINTS', 'ACCEL_FRAME_ID', 'JOINT_FRAME_ID', 'QOS',
    'BagRecorder', 'BagWarning', 'McapStorage', 'read_bag', 'read_metadata', 'iter_messages',
    'bag_file_name', 'typestore',
]

ACCEL_FRAME_ID = 'body'
JOINT_FRAME_ID = ''

_TOPIC_TYPES = frozenset(TOPICS.values())

_JS_FIELDS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # topic -> (joint names, JointState arrays filled), SPEC section 2
    'road/profile': (JOINT_NAMES, ('position', 'velocity')),
    'body/corners': (JOINT_NAMES, ('position', 'velocity', 'effort')),
    'suspension/deflection': (JOINT_NAMES, ('position', 'velocity')),
    'tyre/load': (JOINT_NAMES, ('position', 'effort')),
    'state': (STATE_JOINTS, ('position', 'velocity')),
    'actuator/force': (JOINT_NAMES, ('effort',)),
}

_INF = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE, as Jazzy's recorder writes it
QOS = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
          _INF, _INF, QosLiveliness.AUTOMATIC, _INF, False)
"""Offered QoS stored with every topic: reliable, keep-last 10, volatile (SPEC section 2)."""

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def typestore():
    """Return the rosbags typestore used for (de)serialisation (``ROS2_JAZZY``)."""
    return _TYPESTORE


def bag_file_name(path: str | Path) -> str:
    """Name of the single MCAP file of bag directory `path`: ``NAME_0.mcap``."""
    return f'{Path(path).name}_0.mcap'


class BagWarning(UserWarning):
    """A bag was read only in part (truncated file, incomplete stamps)."""


# --------------------------------------------------------------------------- MCAP writing

_MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MSG_INDEX, _OP_CHUNK_INDEX, _OP_STATS = 0x06, 0x07, 0x08, 0x0B
_OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
_MSG_HEAD = struct.Struct('<BQHIQQ')  # opcode, record length, channel, sequence, log, publish


def _str(s: str) -> bytes:
    b = s.encode()
    return struct.pack('<I', len(b)) + b


def _map(d: Mapping[str, str]) -> bytes:
    body = b''.join(_str(k) + _str(v) for k, v in d.items())
    return struct.pack('<I', len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack('<BQ', op, len(body)) + body


class McapStorage:
    """MCAP storage plugin for `rosbags.rosbag2.Writer` (its ``StorageWriter`` protocol).

    Writes ``<dir>/<dir name>_0.mcap``: header, schemas and channels (before
    the first chunk, so even a file cut short names its topics), chunks of
    about `chunk_size` bytes (uncompressed; zstd at `level` when `compression`
    is ``CompressionMode.STORAGE``, the rosbag2 MCAP way: metadata.yaml then
    says no compression, as for ``ros2 bag record --storage-preset-profile``),
    each followed by its message indexes and a flush to the OS, then on
    `close` the ``rosbag2`` metadata record, the summary (schemas, channels,
    statistics, chunk and metadata indexes, summary offsets) and the footer.
    Memory is bounded: one chunk plus one index entry per chunk.
    """

    def __init__(self, path: Path, compression: CompressionMode, *,
                 chunk_size: int = 768 * 1024, level: int = 1):
        self.path = Path(path) / bag_file_name(path)
        self._file = self.path.open('xb')
        self._compress = compression == CompressionMode.STORAGE
        self._level = level
        self._chunk_size = chunk_size
        self._file.write(_MAGIC)
        self._file.write(_record(_OP_HEADER, _str('ros2') + _str('halfcar-bagio (rosbags writer)')))
        self._schemas: list[bytes] = []
        self._schema_ids: dict[str, int] = {}
        self._channels: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._start = 2**64 - 1
        self._end = 0
        self._new_chunk()

    # -- protocol of rosbags.rosbag2.Writer
    def add_msgtype(self, connection: Connection) -> None:
        """Register the schema of `connection`'s type (encoding ``ros2msg``)."""
        sid = len(self._schemas) + 1
        enc = 'ros2msg' if connection.msgdef.format.name == 'MSG' else 'ros2idl'
        data = connection.msgdef.data.encode()
        rec = _record(_OP_SCHEMA, struct.pack('<H', sid) + _str(connection.msgtype) + _str(enc)
                      + struct.pack('<I', len(data)) + data)
        self._schemas.append(rec)
        self._schema_ids[connection.msgtype] = sid
        self._file.write(rec)

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Register a channel with its QoS and type hash in the channel metadata."""
        ext = connection.ext
        assert isinstance(ext, ConnectionExtRosbag2)
        meta = {'offered_qos_profiles': offered_qos_profiles,
                'topic_type_hash': connection.digest}
        rec = _record(_OP_CHANNEL, struct.pack('<HH', connection.id,
                                               self._schema_ids[connection.msgtype])
                      + _str(connection.topic) + _str(ext.serialization_format) + _map(meta))
        self._channels.append(rec)
        self._counts[connection.id] = 0
        self._file.write(rec)
        self._file.flush()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message with log and publish time `timestamp` [ns]."""
        rec = _MSG_HEAD.pack(_OP_MESSAGE, 22 + len(data), connection.id, 0, timestamp,
                             timestamp) + bytes(data)
        self.write_block(rec, timestamp, ((connection.id, 0),))

    def close(self, version: int, metadata: str) -> None:
        """Finish the file: last chunk, rosbag2 metadata record, summary and footer."""
        del version
        self.flush()
        f = self._file
        meta_offset = f.tell()
        meta = _record(_OP_METADATA, _str('rosbag2') + _map({'serialized_metadata': metadata}))
        f.write(meta)
        f.write(_record(_OP_DATA_END, struct.pack('<I', 0)))
        summary_start = f.tell()
        groups = []
        parts = []
        pos = summary_start

        def group(op, records):
            nonlocal pos
            blob = b''.join(records)
            if blob:
                groups.append((op, pos, len(blob)))
                parts.append(blob)
                pos += len(blob)

        counts = b''.join(struct.pack('<HQ', c, n) for c, n in sorted(self._counts.items()))
        start, end = self.time_span or (0, 0)
        stats = _record(_OP_STATS, struct.pack(
            '<QHIIIIQQI', sum(self._counts.values()), len(self._schemas), len(self._channels),
            0, 1, len(self._chunk_indexes), start, end, len(counts)) + counts)
        group(_OP_SCHEMA, self._schemas)
        group(_OP_CHANNEL, self._channels)
        group(_OP_STATS, [stats])
        group(_OP_CHUNK_INDEX, self._chunk_indexes)
        group(_OP_METADATA_INDEX, [_record(_OP_METADATA_INDEX, struct.pack(
            '<QQ', meta_offset, len(meta)) + _str('rosbag2'))])
        offsets_start = pos
        parts.append(b''.join(_record(_OP_SUMMARY_OFFSET, struct.pack('<BQQ', op, s, n))
                              for op, s, n in groups))
        summary = b''.join(parts)
        footer_head = struct.pack('<BQQQ', _OP_FOOTER, 20, summary_start, offsets_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        f.write(summary + footer_head + struct.pack('<I', crc) + _MAGIC)
        f.close()

    def abort(self) -> None:
        """Close the file as it is (no summary, no footer)."""
        self._file.close()

    # -- bulk path used by BagRecorder
    @property
    def counts(self) -> dict[int, int]:
        """Messages written per channel id, in flushed chunks."""
        return dict(self._counts)

    @property
    def time_span(self) -> tuple[int, int] | None:
        """(first, last) log time [ns] of the flushed messages, None if none."""
        return (self._start, self._end) if any(self._counts.values()) else None

    def write_block(self, block: bytes, timestamp: int, index: tuple) -> None:
        """Append complete message records that share log time `timestamp` [ns].

        `index` is a tuple of ``(channel_id, offset of its record within
        block)``; pass the same tuple object for blocks of the same layout
        (the chunk's message indexes are then built with numpy).
        """
        base = len(self._chunk)
        self._chunk += block
        self._blk_t.append(timestamp)
        self._blk_off.append(base)
        self._blk_idx.append(index)
        if timestamp < self._chunk_start:
            self._chunk_start = timestamp
        if timestamp > self._chunk_end:
            self._chunk_end = timestamp
        self._committed = len(self._chunk)
        if self._committed >= self._chunk_size:
            self.flush()

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._committed = 0
        self._blk_t: list[int] = []
        self._blk_off: list[int] = []
        self._blk_idx: list[tuple] = []
        self._chunk_start = 2**64 - 1
        self._chunk_end = 0

    def _message_index(self) -> dict[int, np.ndarray]:
        """(log time, offset) pairs per channel of the pending chunk, shape (n, 2)."""
        n = len(self._blk_off)
        while n and self._blk_off[n - 1] >= self._committed:
            n -= 1  # interrupted inside write_block: drop the uncommitted tail
        del self._chunk[self._committed:]
        t = np.asarray(self._blk_t[:n], dtype=np.uint64)
        off = np.asarray(self._blk_off[:n], dtype=np.uint64)
        layouts = self._blk_idx[:n]
        out: dict[int, list[np.ndarray]] = {}
        if n and all(x is layouts[0] for x in layouts):
            for cid, rel in layouts[0]:
                out.setdefault(cid, []).append(np.column_stack((t, off + np.uint64(rel))))
        else:
            for ts, base, layout in zip(t, off, layouts):
                for cid, rel in layout:
                    out.setdefault(cid, []).append(np.array([[ts, base + np.uint64(rel)]]))
        return {cid: np.concatenate(v) for cid, v in out.items()}

    def flush(self) -> None:
        """Write the pending chunk and its message indexes, and flush the file to the OS."""
        index = self._message_index()
        if not self._chunk:
            self._new_chunk()
            return
        raw = bytes(self._chunk)
        comp, data = ('zstd', zstd.compress(raw, self._level)) if self._compress else ('', raw)
        f = self._file
        chunk_offset = f.tell()
        rec = _record(_OP_CHUNK, struct.pack('<QQQI', self._chunk_start, self._chunk_end,
                                             len(raw), zlib.crc32(raw))
                      + _str(comp) + struct.pack('<Q', len(data)) + data)
        f.write(rec)
        index_start = f.tell()
        offsets = []
        for cid in sorted(index):
            offsets.append(struct.pack('<HQ', cid, f.tell()))
            pairs = index[cid].astype('<u8').tobytes()
            f.write(_record(_OP_MSG_INDEX, struct.pack('<HI', cid, len(pairs)) + pairs))
            self._counts[cid] += len(index[cid])
        index_end = f.tell()
        f.flush()
        self._start = min(self._start, self._chunk_start)
        self._end = max(self._end, self._chunk_end)
        offs = b''.join(offsets)
        self._chunk_indexes.append(_record(_OP_CHUNK_INDEX, struct.pack(
            '<QQQQI', self._chunk_start, self._chunk_end, chunk_offset, len(rec), len(offs))
            + offs + struct.pack('<Q', index_end - index_start) + _str(comp)
            + struct.pack('<QQ', len(data), len(raw))))
        self._new_chunk()


class _Rosbag2Writer(Writer):
    """rosbags' rosbag2 writer with `McapStorage` as its MCAP plugin."""

    def __init__(self, path: Path, *, chunk_size: int, level: int):
        super().__init__(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.STORAGE_PLUGINS = {StoragePlugin.MCAP: lambda p, c: McapStorage(
            p, c, chunk_size=chunk_size, level=level)}


# --------------------------------------------------------------------------- step templates

def _sentinels(n: int, start: int) -> list[float]:
    # distinct doubles whose 8 bytes cannot occur by accident in a small message
    return [struct.unpack('<d', struct.pack('<Q', 0x7FF5A5A500000000 | ((start + i) << 8)
                                            | 0x5A))[0] for i in range(n)]


def _message(topic: str, sec: int, nsec: int, values: list[float]):
    """Build a `topic` message with stamp (sec, nsec) and its variable fields = `values`."""
    ts = _TYPESTORE.types
    header = ts['std_msgs/msg/Header'](
        stamp=ts['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec),
        frame_id=ACCEL_FRAME_ID if topic == 'body/accel' else JOINT_FRAME_ID)
    if topic == 'body/accel':
        v3 = ts['geometry_msgs/msg/Vector3']
        return ts['geometry_msgs/msg/AccelStamped'](header=header, accel=ts[
            'geometry_msgs/msg/Accel'](linear=v3(x=0.0, y=0.0, z=values[0]),
                                       angular=v3(x=0.0, y=values[1], z=0.0)))
    names, filled = _JS_FIELDS[topic]
    n = len(names)
    arrays = {k: np.empty(0) for k in ('position', 'velocity', 'effort')}
    for i, k in enumerate(filled):
        arrays[k] = np.array(values[i * n:(i + 1) * n], dtype=float)
    return ts['sensor_msgs/msg/JointState'](header=header, name=list(names), **arrays)


def _n_values(topic: str) -> int:
    if topic == 'body/accel':
        return 2
    names, filled = _JS_FIELDS[topic]
    return len(names) * len(filled)


def serialize(topic: str, stamp_ns: int, values) -> bytes:
    """CDR bytes of `topic` through rosbags' serialiser (the reference for the templates).

    `values` are the variable fields in recording order: ``[heave, pitch]`` for
    ``body/accel``, else the filled JointState arrays one after the other.
    """
    sec, nsec = divmod(int(stamp_ns), 10**9)
    msg = _message(topic, sec, nsec, [float(v) for v in values])
    return bytes(_TYPESTORE.serialize_cdr(msg, TOPICS[topic]))


class _StepTemplate:
    """One simulation step (seven MCAP message records) as one `struct.Struct`.

    Built by serialising each message with sentinel values through rosbags
    and locating them, so the packed bytes equal rosbags' output exactly. The
    constant stretches become ``s`` fields whose bytes sit in `args`; the
    variable runs (log + publish time, stamp, each filled array) are the
    `slots` ``(index in args, length)``, in the order `BagRecorder.record`
    fills them.
    """

    def __init__(self, channel_ids: Mapping[str, int]):
        segments: list[tuple[str, Any]] = []  # ('s', bytes) or (code, count)
        self.index: list[tuple[int, int]] = []  # (channel id, record offset in the step)
        size = 0
        for k, topic in enumerate(TOPICS):
            sec, nsec = 0x5AA5A55A, 0x3A5A5A5A  # nanosec < 1e9
            vals = _sentinels(_n_values(topic), 16 * k + 1)
            payload = serialize(topic, sec * 10**9 + nsec, vals)
            fields = [(payload.index(struct.pack('<iI', sec, nsec)), 'iI', 8)]
            for v in vals:
                pat = struct.pack('<d', v)
                if payload.count(pat) != 1:
                    raise AssertionError(f'{topic}: sentinel found {payload.count(pat)} times')
                fields.append((payload.index(pat), 'd', 8))
            fields.sort()
            head = _MSG_HEAD.pack(_OP_MESSAGE, 22 + len(payload), channel_ids[topic], 0, 0, 0)
            self.index.append((channel_ids[topic], size))
            segments.append(('s', head[:_MSG_HEAD.size - 16]))
            segments.append(('QQ', 2))
            pos = 0
            for off, code, width in fields:
                if off > pos:
                    segments.append(('s', payload[pos:off]))
                if code == 'd' and off == pos and segments[-1][0] == 'd':
                    segments[-1] = ('d', segments[-1][1] + 1)  # contiguous array element
                else:
                    segments.append((code, len(code)))
                pos = off + width
            segments.append(('s', payload[pos:]))
            size += _MSG_HEAD.size + len(payload)
        # struct arguments are picked by one itemgetter from the list
        # consts + [ns, sec, nsec] + values (the 30 floats of one step)
        fmt = ['<']
        consts: list[bytes] = [s for code, s in segments if code == 's' and s]
        picks: list[int] = []
        nc = len(consts)
        k_const = 0
        k_val = nc + 3
        for code, val in segments:
            if code == 's':
                if val:
                    fmt.append(f'{len(val)}s')
                    picks.append(k_const)
                    k_const += 1
            elif code == 'QQ':
                fmt.append(code)
                picks += [nc, nc]
            elif code == 'iI':
                fmt.append(code)
                picks += [nc + 1, nc + 2]
            else:
                fmt.append(f'{val}d')
                picks += range(k_val, k_val + val)
                k_val += val
        self.consts = consts
        self.n_values = k_val - nc - 3
        self.pick = operator.itemgetter(*picks)
        self.struct = struct.Struct(''.join(fmt))
        if self.struct.size != size:
            raise AssertionError('step template size mismatch')
        self.size = size

    def pack(self, ns: int, values) -> bytes:
        """Pack the step for stamp `ns` [ns] and the flat float `values` into bytes."""
        sec, nsec = divmod(ns, 1000000000)
        return self.struct.pack(*self.pick(self.consts + [ns, sec, nsec] + values))


# --------------------------------------------------------------------------- recorder

class BagRecorder:
    """Record the embedded graph's steps to a rosbag2 MCAP bag.

    The recorder interface of `run_graph` and `RunBuffer`:
    ``record(t, road, road_rate, out, x, u)``. Use it as a context manager;
    on leaving, also by an exception or KeyboardInterrupt, the bag is closed
    properly (summary, footer, metadata.yaml) and the exception propagates.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist); the MCAP file inside is
        ``NAME_0.mcap``.
    namespace : str
        Prefix of the topic names, ``/halfcar`` by default; ``/`` for none.
    custom_data : dict of str to str, optional
        Stored in metadata.yaml ``custom_data`` (e.g. the run's parameters
        as JSON); see `read_metadata`.
    compress : bool
        zstd chunk compression (about 7 times smaller, a few µs per step).
    chunk_size : int
        Uncompressed chunk size [bytes]; a hard kill loses at most one chunk
        (768 KiB, about 0.8 s of simulation, as rosbag2's default).
    """

    def __init__(self, path, namespace: str = '/halfcar',
                 custom_data: dict[str, str] | None = None, *, compress: bool = True,
                 chunk_size: int = 768 * 1024, level: int = 1):
        self.path = Path(path)
        ns = '/' + namespace.strip('/')
        self.namespace = ns
        self.topics = {rel: (ns.rstrip('/') + '/' + rel) for rel in TOPICS}
        self._writer = _Rosbag2Writer(self.path, chunk_size=chunk_size, level=level)
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for k, v in (custom_data or {}).items():
            self._writer.set_custom_data(str(k), v if isinstance(v, str) else json.dumps(v))
        self._storage: McapStorage | None = None
        self.steps = 0

    # -- lifecycle
    def open(self) -> 'BagRecorder':
        """Create the bag directory and register the seven topics."""
        w = self._writer
        w.open()
        conns = {rel: w.add_connection(self.topics[rel], TOPICS[rel], typestore=_TYPESTORE,
                                       offered_qos_profiles=[QOS]) for rel in TOPICS}
        self._conns = conns
        self._storage = w.storage
        tpl = _StepTemplate({rel: c.id for rel, c in conns.items()})
        self._template = tpl
        self._head = tpl.consts
        self._pick = tpl.pick
        self._pack = tpl.struct.pack
        self._index = tuple(tpl.index)
        return self

    def close(self) -> None:
        """Finish the bag (idempotent)."""
        if self._storage is None:
            return
        w = self._writer
        storage, self._storage = self._storage, None
        try:
            # the bulk path bypasses Writer.write: give it the counts and time span
            storage.flush()
            w.counts.update(storage.counts)
            if (span := storage.time_span) is not None:
                w.min_timestamp, w.max_timestamp = span
        except BaseException:
            w.abort()
            raise
        try:
            w.close()
        except BaseException:
            w.abort()
            raise

    def __enter__(self) -> 'BagRecorder':
        """Open the bag."""
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> bool:
        """Close the bag properly, also on an exception, and let the exception propagate."""
        self.close()
        return False

    # -- the hot path
    def record(self, t: float, road, road_rate, out, x, u) -> None:
        """Write the seven messages of one step, all stamped `t` [s].

        Arguments as `RunBuffer.record`: road heights and rates [front, rear],
        the plant `Outputs`, the state `x` (8,) and the applied force `u` (2,).
        """
        if self._storage is None:
            raise RuntimeError('BagRecorder is not open (use it as a context manager)')
        ns = round(t * 1e9)
        try:
            values = np.concatenate((
                road, road_rate, (out.heave_acc, out.pitch_acc),
                out.corner_pos, out.corner_vel, out.corner_acc,
                out.deflection, out.deflection_rate, out.tyre_deflection, out.tyre_load,
                x, u), dtype=float).tolist()
            if len(values) != 30:
                raise ValueError
            sec, nsec = divmod(ns, 1000000000)
            block = self._pack(*self._pick(self._head + [ns, sec, nsec] + values))
        except (struct.error, TypeError, ValueError):
            raise ValueError('BagRecorder records one vehicle: road, road_rate, the pairs of '
                             '`out` and u must have shape (2,), x shape (8,)') from None
        self._storage.write_block(block, ns, self._index)
        self.steps += 1


# --------------------------------------------------------------------------- reading

def _mcap_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return sorted(path.glob('*.mcap'))


def _scan_mcap(file: Path, stats: dict) -> Iterator[tuple[str, str, str, int, bytes]]:
    """Forward scan of an MCAP file, tolerant of truncation.

    Yields ``(topic, msgtype, msgdef, log_time, data)``; stops quietly at the
    first incomplete record or bad chunk and sets ``stats['truncated']``.
    """
    data = memoryview(file.read_bytes())
    schemas: dict[int, tuple[str, str]] = {}
    channels: dict[int, tuple[str, int]] = {}

    def records(buf, pos, end, nested):
        while pos + 9 <= end:
            op, length = struct.unpack_from('<BQ', buf, pos)
            body_start = pos + 9
            if body_start + length > end:
                if not nested:
                    stats['truncated'] = True
                return
            yield op, buf[body_start:body_start + length]
            pos = body_start + length
        if pos != end and not nested:
            stats['truncated'] = True

    def string(buf, pos):
        (n,) = struct.unpack_from('<I', buf, pos)
        return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n

    def handle(op, body):
        if op == _OP_SCHEMA:
            (sid,) = struct.unpack_from('<H', body, 0)
            name, p = string(body, 2)
            _, p = string(body, p)
            sdata, _ = string(body, p)
            schemas[sid] = (name, sdata)
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from('<HH', body, 0)
            topic, _ = string(body, 4)
            channels[cid] = (topic, sid)
        elif op == _OP_MESSAGE:
            cid, _, log_time, _ = struct.unpack_from('<HIQQ', body, 0)
            if cid in channels:
                topic, sid = channels[cid]
                name, sdata = schemas.get(sid, ('', ''))
                return topic, name, sdata, log_time, bytes(body[22:])
        return None

    if bytes(data[:8]) != _MAGIC:
        raise ValueError(f'{file}: not an MCAP file')
    for op, body in records(data, 8, len(data), False):
        if op == _OP_CHUNK:
            try:
                _, _, usize, crc = struct.unpack_from('<QQQI', body, 0)
                comp, p = string(body, 28)
                (csize,) = struct.unpack_from('<Q', body, p)
                payload = bytes(body[p + 8:p + 8 + csize])
                if comp == 'zstd':
                    raw = zstd.decompress(payload)
                elif comp == '':
                    raw = payload
                elif comp == 'lz4':
                    import lz4.frame
                    raw = lz4.frame.decompress(payload)
                else:
                    raise ValueError(f'unknown chunk compression {comp!r}')
                if len(raw) != usize or (crc and zlib.crc32(raw) != crc):
                    raise ValueError('chunk size or CRC mismatch')
            except Exception:  # noqa: BLE001 - a damaged chunk ends the readable part
                stats['truncated'] = True
                return
            for op2, body2 in records(memoryview(raw), 0, len(raw), True):
                m = handle(op2, body2)
                if m is not None:
                    yield m
        elif op in (_OP_FOOTER, _OP_DATA_END):
            return
        else:
            m = handle(op, body)
            if m is not None:
                yield m


def _raw_messages(path: Path, stats: dict) -> Iterator[tuple[str, str, str, int, bytes]]:
    """``(topic, msgtype, msgdef, log_time, data)`` of every message of bag `path`."""
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - incomplete bag: scan what is there
        files = _mcap_files(path)
        if not files:
            raise FileNotFoundError(f'{path}: no metadata.yaml and no .mcap file') from exc
        stats['fallback'] = str(exc)
        for f in files:
            yield from _scan_mcap(f, stats)
        return
    try:
        for conn, log_time, data in reader.messages():
            yield conn.topic, conn.msgtype, conn.msgdef.data, log_time, data
    finally:
        reader.close()


def _deserializer():
    known: set[str] = set()

    def deserialize(msgtype: str, msgdef: str, data: bytes):
        if msgtype not in known and msgtype not in _TYPESTORE.types:
            from rosbags.typesys import get_types_from_msg
            _TYPESTORE.register(get_types_from_msg(msgdef.split('=' * 80)[0], msgtype))
        known.add(msgtype)
        return _TYPESTORE.deserialize_cdr(data, msgtype)
    return deserialize


def iter_messages(path, topics=None) -> Iterator[tuple[str, int, Any]]:
    """Messages of a bag in file order, deserialised.

    Parameters
    ----------
    path : str or Path
        Bag directory (or a single ``.mcap`` file).
    topics : collection of str, optional
        Fully qualified topic names to keep; all by default.

    Yields
    ------
    topic : str
    stamp_ns : int
        header.stamp [ns] when the message has a header, else the log time.
    msg : rosbags message object
    """
    stats: dict = {}
    deserialize = _deserializer()
    keep = None if topics is None else set(topics)
    for topic, msgtype, msgdef, log_time, data in _raw_messages(Path(path), stats):
        if keep is not None and topic not in keep:
            continue
        msg = deserialize(msgtype, msgdef, data)
        h = getattr(msg, 'header', None)
        stamp = log_time if h is None else h.stamp.sec * 10**9 + h.stamp.nanosec
        yield topic, stamp, msg
    _warn_truncated(path, stats)


def _warn_truncated(path, stats) -> None:
    if stats.get('truncated') or stats.get('fallback'):
        warnings.warn(f'{path}: incomplete bag (no metadata.yaml or summary); read up to '
                      f'its last complete chunk', BagWarning, stacklevel=3)


def _detect_namespace(topic_names, namespace: str | None) -> str:
    found: dict[str, set[str]] = {}
    for name in topic_names:
        for rel in TOPICS:
            if name == '/' + rel or name.endswith('/' + rel):
                ns = name[:len(name) - len(rel) - 1] or '/'
                found.setdefault(ns, set()).add(rel)
    if namespace is not None:
        ns = '/' + namespace.strip('/')
        if ns not in found:
            raise ValueError(f'no halfcar topics under namespace {ns!r} '
                             f'(found: {sorted(found) or "none"})')
        return ns
    complete = [ns for ns, rels in found.items() if len(rels) == len(TOPICS)]
    if len(complete) == 1:
        return complete[0]
    if not complete:
        best = max(found.items(), key=lambda kv: len(kv[1]), default=('', set()))
        missing = sorted(set(TOPICS) - best[1])
        raise ValueError(f'bag lacks halfcar topics {missing} '
                         f'(namespace {best[0] or "none found"!r})')
    raise ValueError(f'several halfcar namespaces in the bag: {sorted(complete)}; pass namespace')


def _ordered(msg, names, field) -> np.ndarray:
    """JointState array `field` in the order `names` (NaN where absent)."""
    arr = np.asarray(getattr(msg, field), dtype=float)
    got = list(msg.name)
    if got[:len(names)] == list(names) and len(arr) >= len(names):
        return arr[:len(names)]
    out = np.full(len(names), np.nan)
    for i, n in enumerate(names):
        if n in got and got.index(n) < len(arr):
            out[i] = arr[got.index(n)]
    return out


def _extract(rel: str, msg) -> np.ndarray:
    """Return the values of one message as a flat row (layout of `_n_values`)."""
    if rel == 'body/accel':
        return np.array([msg.accel.linear.z, msg.accel.angular.y])
    names, filled = _JS_FIELDS[rel]
    return np.concatenate([_ordered(msg, names, f) for f in filled])


class _TopicLayout:
    """Byte layout of one topic's CDR payload as this module writes it (for bulk decoding)."""

    _cache: dict[str, '_TopicLayout'] = {}

    def __init__(self, rel: str):
        sec, nsec = 0x5AA5A55A, 0x3A5A5A5A
        vals = _sentinels(_n_values(rel), 1)
        payload = serialize(rel, sec * 10**9 + nsec, vals)
        self.size = len(payload)
        self.template = np.frombuffer(payload, np.uint8)
        self.stamp = payload.index(struct.pack('<iI', sec, nsec))
        self.values = np.array([payload.index(struct.pack('<d', v)) for v in vals])
        variable = np.zeros(self.size, bool)
        variable[self.stamp:self.stamp + 8] = True
        for o in self.values:
            variable[o:o + 8] = True
        self.const = ~variable

    @classmethod
    def of(cls, rel: str) -> '_TopicLayout':
        if rel not in cls._cache:
            cls._cache[rel] = cls(rel)
        return cls._cache[rel]

    def decode(self, payloads: list[bytes]) -> tuple[np.ndarray, np.ndarray] | None:
        """(stamps [ns], values (n, k)) of `payloads`, or None if any differs in layout."""
        n = len(payloads)
        if n == 0 or any(len(p) != self.size for p in payloads):
            return None
        arr = np.frombuffer(b''.join(payloads), np.uint8).reshape(n, self.size)
        if not np.array_equal(arr[:, self.const], np.broadcast_to(
                self.template[self.const], (n, int(self.const.sum())))):
            return None
        st = np.ascontiguousarray(arr[:, self.stamp:self.stamp + 8])
        sec = st[:, :4].copy().view('<i4')[:, 0].astype(np.int64)
        nsec = st[:, 4:].copy().view('<u4')[:, 0].astype(np.int64)
        cols = self.values[:, None] + np.arange(8)
        values = np.ascontiguousarray(arr[:, cols]).view('<f8').reshape(n, len(self.values))
        return sec * 10**9 + nsec, values.astype(float)


def _decode_topic(rel: str, raw: list[tuple[str, str, bytes]], deserialize):
    """(stamps [ns], values (n, k)) of one topic's messages; bulk when the layout allows."""
    fast = _TopicLayout.of(rel).decode([bytes(d) for _, _, d in raw])
    if fast is not None:
        return fast
    stamps, rows = [], []
    for mtype, msgdef, data in raw:
        msg = deserialize(mtype, msgdef, data)
        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        rows.append(_extract(rel, msg))
    return (np.array(stamps, dtype=np.int64),
            np.array(rows, dtype=float).reshape(len(rows), _n_values(rel)))


def read_bag(path, namespace: str | None = None) -> RunData:
    """Read a halfcar bag into a `RunData`.

    Works for bags of `BagRecorder` and of ``ros2 bag record`` alike: the
    seven topics of `TOPICS` are found under any namespace (auto-detected
    from the topic names when `namespace` is None), other topics are ignored.
    Topics are aligned on header.stamp; a stamp that lacks any of the seven
    topics is dropped (a `BagWarning` says how many), and of duplicate stamps
    on one topic the last message wins. An incomplete bag (hard kill) is read
    up to its last complete chunk, with a `BagWarning`.

    Parameters
    ----------
    path : str or Path
        Bag directory (or a single ``.mcap`` file).
    namespace : str, optional
        Topic namespace, e.g. ``/halfcar``; detected when None.

    Returns
    -------
    RunData
        Samples at the common stamps, in time order; ``t`` = stamp / 1e9 [s].
    """
    path = Path(path)
    stats: dict = {}
    deserialize = _deserializer()
    rows: dict[str, list[tuple[str, str, bytes]]] = {}
    for topic, msgtype, msgdef, _, data in _raw_messages(path, stats):
        raw = rows.setdefault(topic, [])
        if msgtype in _TOPIC_TYPES:
            raw.append((msgtype, msgdef, data))
    ns = _detect_namespace(rows, namespace)
    prefix = ns.rstrip('/') + '/'
    decoded = {}
    for rel, msgtype in TOPICS.items():
        raw = rows.get(prefix + rel, [])
        if any(mtype != msgtype for mtype, _, _ in raw):
            raise ValueError(f'{prefix + rel} has a type other than {msgtype}')
        stamps, values = _decode_topic(rel, raw, deserialize)
        # of duplicate stamps the last message wins
        order = np.argsort(stamps, kind='stable')
        stamps, values = stamps[order], values[order]
        last = np.append(stamps[1:] != stamps[:-1], True) if len(stamps) else np.zeros(0, bool)
        decoded[rel] = (stamps[last], values[last])
    all_stamps = np.unique(np.concatenate([s for s, _ in decoded.values()]))
    common = all_stamps
    for s, _ in decoded.values():
        common = np.intersect1d(common, s, assume_unique=True)
    _warn_truncated(path, stats)
    if len(all_stamps) > len(common):
        warnings.warn(f'{path}: dropped {len(all_stamps) - len(common)} of {len(all_stamps)} '
                      f'stamps that lack one of the {len(TOPICS)} topics', BagWarning,
                      stacklevel=2)
    cols = {}
    for rel, (s, v) in decoded.items():
        cols[rel] = v[np.searchsorted(s, common)]
    rp, acc, co = cols['road/profile'], cols['body/accel'], cols['body/corners']
    de, ty, st = cols['suspension/deflection'], cols['tyre/load'], cols['state']
    return RunData(
        t=common.astype(float) / 1e9,
        road=rp[:, 0:2], road_rate=rp[:, 2:4],
        heave_acc=acc[:, 0], pitch_acc=acc[:, 1],
        corner_pos=co[:, 0:2], corner_vel=co[:, 2:4], corner_acc=co[:, 4:6],
        deflection=de[:, 0:2], deflection_rate=de[:, 2:4],
        tyre_deflection=ty[:, 0:2], tyre_load=ty[:, 2:4],
        position=st[:, 0:4], velocity=st[:, 4:8],
        force=cols['actuator/force'][:, 0:2],
    )


def read_metadata(path) -> dict[str, str]:
    """Return the ``custom_data`` of a bag's metadata ({} when there is none).

    Falls back to the ``rosbag2`` metadata record inside the MCAP file when
    metadata.yaml is missing but the file was closed.
    """
    path = Path(path)
    meta = path / 'metadata.yaml'
    if meta.exists():
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        return dict(info.get('custom_data') or {})
    for f in _mcap_files(path):
        try:
            from mcap.reader import make_reader
            with f.open('rb') as fh:
                for rec in make_reader(fh).iter_metadata():
                    if rec.name == 'rosbag2':
                        info = yaml.safe_load(rec.metadata['serialized_metadata'])
                        return dict(info.get('custom_data') or {})
        except Exception:  # noqa: BLE001 - no summary: no metadata to read
            continue
    return {}
