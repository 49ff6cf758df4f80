"""What a halfcar bag holds, shared by the writer, the reader and the recovery tool.

The seven topics of SPEC section 2, their QoS, the rosbags typestore that is
the reference serialiser, and the fixed byte layout of each topic's CDR
payload as this project writes it (`TopicLayout`, and of one step of seven
records, `StepLayout`): where the stamp and each value sit, found in the
topic's sentinel payload (`halfcar_plant.wire.Slots`; the payloads rosbags
makes are frozen in `frozen`). The writer fills that layout with numpy; the
reader checks its constant bytes and gathers the values back, so both stay
byte-identical to ``serialize_cdr``.

Which fields each topic carries, its joint names and frame ids are the table
`halfcar_plant.topics.FIELDS` (``body/accel`` in frame ``body``, every
``JointState`` with an empty frame_id, the ROS convention for joint states;
JointState arrays that a topic does not use are empty).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from halfcar_bags import frozen
from halfcar_plant.rundata import RECORD_COLUMNS, RunData, record_rows
from halfcar_plant.topics import (ACCEL_FRAME_ID, FIELDS, JOINT_FRAME_ID, JOINT_NAMES,
                                  JOINT_STATE_TOPICS, STATE_JOINTS, TOPICS)
from halfcar_plant.wire import NS_PER_S, Slots, WireLayout
from halfcar_plant.wire import sentinel_payload as _sentinel_payload

__all__ = ['TOPICS', 'JOINT_NAMES', 'STATE_JOINTS', 'ACCEL_FRAME_ID', 'JOINT_FRAME_ID',
           'JS_FIELDS', 'SOURCES', 'BagError', 'BagWarning', 'typestore', 'serialize',
           'n_values', 'TopicLayout', 'StepLayout', 'layout', 'wire_layout',
           'bag_file_name', 'qos_profiles', 'QOS_TEXT']

JS_FIELDS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    t: (FIELDS[t].names, FIELDS[t].arrays) for t in JOINT_STATE_TOPICS}
"""JointState topic -> (joint names, JointState arrays filled), from `topics.FIELDS`."""

SOURCES: Mapping[str, tuple[str, ...]] = {t: f.sources for t, f in FIELDS.items()}
"""Topic -> the RunData fields its values come from, in payload order (`topics.FIELDS`)."""

_INF = {'sec': 9223372036, 'nsec': 854775807}  # RMW_DURATION_INFINITE, as Jazzy writes it


def qos_profiles() -> list[dict]:
    """Offered QoS of every topic, rosbag2 metadata version 9: reliable, keep-last 10."""
    return [{'avoid_ros_namespace_conventions': False, 'deadline': dict(_INF), 'depth': 10,
             'durability': 'volatile', 'history': 'keep_last', 'lifespan': dict(_INF),
             'liveliness': 'automatic', 'liveliness_lease_duration': dict(_INF),
             'reliability': 'reliable'}]


QOS_TEXT = yaml.safe_dump(qos_profiles(), default_flow_style=False).strip()
"""The same QoS as the YAML string stored in channel metadata ``offered_qos_profiles``."""

_REC = struct.Struct('<BQHIQQ')  # message record head: opcode, length, channel, sequence, times


class BagError(ValueError):
    """A bag that cannot be read or written: one line naming the file and what is wrong."""


class BagWarning(UserWarning):
    """A bag was read only in part (damage, truncation, incomplete stamps)."""


@lru_cache(maxsize=None)
def typestore():
    """Return the rosbags typestore used for (de)serialisation (``ROS2_JAZZY``).

    Built on first use (0.1-0.3 s): writing a bag of the seven topics does not need it
    (`frozen`).
    """
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@lru_cache(maxsize=None)
def definition(msgtype: str) -> tuple[str, str]:
    """(full ros2msg definition with its dependencies, RIHS01 type hash) of `msgtype`."""
    if msgtype in frozen.DEFINITIONS:
        return frozen.DEFINITIONS[msgtype]
    return reference_definition(msgtype)


def reference_definition(msgtype: str) -> tuple[str, str]:
    """`definition` computed by rosbags (the reference of `frozen.DEFINITIONS`)."""
    ts = typestore()
    return ts.generate_msgdef(msgtype, ros_version=2)[0], ts.hash_rihs01(msgtype)


def bag_file_name(path: str | Path) -> str:
    """Name of the single MCAP file of bag directory `path`: ``NAME_0.mcap``."""
    return f'{Path(path).name}_0.mcap'


def n_values(topic: str) -> int:
    """Number of float values one message of `topic` carries."""
    return FIELDS[topic].n_values


def _message(topic: str, sec: int, nsec: int, values: list[float]):
    ts = typestore().types
    header = ts['std_msgs/msg/Header'](
        stamp=ts['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec),
        frame_id=ACCEL_FRAME_ID if topic == 'body/accel' else JOINT_FRAME_ID)
    if topic == 'body/accel':
        v3 = ts['geometry_msgs/msg/Vector3']
        return ts['geometry_msgs/msg/AccelStamped'](header=header, accel=ts[
            'geometry_msgs/msg/Accel'](linear=v3(x=0.0, y=0.0, z=values[0]),
                                       angular=v3(x=0.0, y=values[1], z=0.0)))
    names, filled = JS_FIELDS[topic]
    n = len(names)
    arrays = {k: np.empty(0) for k in ('position', 'velocity', 'effort')}
    for i, k in enumerate(filled):
        arrays[k] = np.array(values[i * n:(i + 1) * n], dtype=float)
    return ts['sensor_msgs/msg/JointState'](header=header, name=list(names), **arrays)


def serialize(topic: str, stamp_ns: int, values) -> bytes:
    """CDR bytes of `topic` through rosbags' serialiser (the reference for the layouts).

    `values` are the variable fields in recording order: ``[heave, pitch]`` for
    ``body/accel``, else the filled JointState arrays one after the other.
    """
    sec, nsec = divmod(int(stamp_ns), 10**9)
    msg = _message(topic, sec, nsec, [float(v) for v in values])
    return bytes(typestore().serialize_cdr(msg, TOPICS[topic]))


def sentinel_payload(topic: str) -> bytes:
    """`topic`'s sentinel payload (`halfcar_plant.wire.sentinel_payload`) through rosbags."""
    return _sentinel_payload(lambda sec, nsec, values: serialize(
        topic, sec * NS_PER_S + nsec, values), n_values(topic))


class TopicLayout:
    """Byte layout of one topic's CDR payload as this project writes it.

    Attributes
    ----------
    size : int
        Payload length [bytes].
    template : ndarray of uint8, shape (size,)
        The payload with zero stamp and zero values.
    stamp : int
        Offset of ``header.stamp`` (int32 sec, uint32 nanosec).
    values : ndarray of int, shape (n_values,)
        Offset of each float64 value, in recording order.
    groups : list of (RunData field, offset, width)
        The values grouped by the `SOURCES` field they come from (contiguous).
    const : ndarray of bool, shape (size,)
        True where the byte is the same in every message.
    """

    def __init__(self, topic: str):
        payload = frozen.SENTINEL_PAYLOADS.get(topic) or sentinel_payload(topic)
        self.slots = Slots(payload, n_values(topic))
        self.size = self.slots.size
        self.stamp = self.slots.stamp
        offsets = list(self.slots.values)
        self.values = np.array(offsets)
        variable = np.zeros(self.size, bool)
        for o in (self.stamp, *offsets):
            variable[o:o + 8] = True
        self.const = ~variable
        tpl = np.frombuffer(payload, np.uint8).copy()
        tpl[variable] = 0
        self.template = tpl
        self.groups = []
        k = 0
        width = FIELDS[topic].width
        for name in SOURCES[topic]:
            first = offsets[k]
            if offsets[k:k + width] != list(range(first, first + 8 * width, 8)):
                raise AssertionError(f'{topic}: {name} is not contiguous')
            self.groups.append((name, first, width))
            k += width

    def decode(self, buf: np.ndarray, starts: np.ndarray):
        """Stamps [ns] and values (n, k) of payloads at byte offsets `starts` of `buf`.

        Returns None if any payload differs from the layout in a constant byte
        (another writer's frame_id or joint order: decode those one by one).
        """
        n, size = len(starts), self.size
        step = int(starts[1] - starts[0]) if n > 1 else size
        if n and step >= size and int(starts[0]) + step * (n - 1) + size <= len(buf) and (
                n < 3 or np.all(np.diff(starts) == step)):
            rows = np.lib.stride_tricks.as_strided(buf[int(starts[0]):], shape=(n, size),
                                                   strides=(step, 1), writeable=False)
        else:
            rows = buf[starts[:, None] + np.arange(size)]
        if ((rows != self.template) & self.const).any():
            return None
        st = rows[:, self.stamp:self.stamp + 8].copy()
        sec = st[:, :4].copy().view('<i4')[:, 0].astype(np.int64)
        nsec = st[:, 4:].copy().view('<u4')[:, 0].astype(np.int64)
        values = np.empty((n, len(self.values)))
        k = 0
        for _, off, width in self.groups:
            values[:, k:k + width] = rows[:, off:off + 8 * width].copy().view('<f8')
            k += width
        return sec * 10**9 + nsec, values


class StepLayout:
    """One step (seven message records) as a numpy structured dtype over a byte template."""

    def __init__(self, channel_ids: dict[str, int]):
        names, formats, offsets = [], [], []
        template = b''
        self.record_offsets: list[tuple[int, int]] = []  # (channel id, offset in the step)
        self.values: list[tuple[str, str, int]] = []  # (dtype field, RunData field, width)
        for k, topic in enumerate(TOPICS):
            lay = layout(topic)
            base = len(template)
            cid = channel_ids[topic]
            self.record_offsets.append((cid, base))
            template += _REC.pack(5, 22 + lay.size, cid, 0, 0, 0) + lay.template.tobytes()
            head = [(f'log{k}', '<u8', 15), (f'pub{k}', '<u8', 23),
                    (f'sec{k}', '<i4', 31 + lay.stamp), (f'nsec{k}', '<u4', 35 + lay.stamp)]
            for name, fmt, off in head:
                names.append(name)
                formats.append(fmt)
                offsets.append(base + off)
            for src, off, width in lay.groups:
                names.append(f'{k}:{src}')
                formats.append('<f8' if width == 1 else ('<f8', (width,)))
                offsets.append(base + 31 + off)
                self.values.append((f'{k}:{src}', src, width))
        self.size = len(template)
        self.template = np.frombuffer(template, np.uint8)
        self.dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                               'itemsize': self.size})
        self.n_topics = len(TOPICS)
        variable = np.zeros(self.size, bool)
        for name in names:
            off, size = offsets[names.index(name)], self.dtype[name].itemsize
            variable[off:off + size] = True
        self.const = ~variable
        self._words: tuple | None = None
        self._write_plan(names, offsets)

    def _write_plan(self, names: list[str], offsets: list[int]) -> None:
        """`write`'s view of a step: few, wide fields.

        Per topic the log and publish times (adjacent u64) as one field of 2, and sec and
        nanosec (adjacent 32-bit) as one u64 word; the values as runs that are contiguous
        both in the payload and in the record row (e.g. corner pos, vel, acc: 6 doubles).
        """
        column = {name: i for name, i, _ in RECORD_COLUMNS}
        at = dict(zip(names, offsets))
        fields: list[tuple[str, object, int]] = []
        for k in range(self.n_topics):
            fields += [(f'lp{k}', ('<u8', (2,)), at[f'log{k}']), (f'st{k}', '<u8', at[f'sec{k}'])]
        runs: list[list[int]] = []           # [payload offset, first column, width]
        for name, src, width in self.values:
            off, col = at[name], column[src]
            last = runs[-1] if runs else None
            if last and last[0] + 8 * last[2] == off and last[1] + last[2] == col:
                last[2] += width
            else:
                runs.append([off, col, width])
        self.runs = [(f'run{i}', col, width) for i, (_, col, width) in enumerate(runs)]
        fields += [(f'run{i}', ('<f8', (width,)), off) for i, (off, _, width) in enumerate(runs)]
        self.write_dtype = np.dtype({'names': [f[0] for f in fields],
                                     'formats': [f[1] for f in fields],
                                     'offsets': [f[2] for f in fields], 'itemsize': self.size})

    def write(self, out: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Serialise the steps `rows` (m, RECORD_WIDTH) into `out` (uint8, m * size);
        returns their stamps [ns]."""
        ns = np.round(rows[:, 0] * 1e9).astype(np.int64)
        m = len(ns)
        out.reshape(m, self.size)[:] = self.template
        arr = out.view(self.write_dtype)
        lp = ns.astype(np.uint64)[:, None]
        sec, nsec = np.divmod(ns, 1_000_000_000)
        st = (sec.astype(np.uint32).astype(np.uint64)
              | (nsec.astype(np.uint64) << np.uint64(32)))
        for k in range(self.n_topics):
            arr[f'lp{k}'] = lp
            arr[f'st{k}'] = st
        for name, col, width in self.runs:
            arr[name] = rows[:, col:col + width]
        return ns

    def _const_words(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Template, constant-byte mask and scratch of m steps as 64-bit words (cached for
        one m): a chunk checked word by word, xor then and, costs a fifth of a byte-wise
        comparison. The bytes past the last whole word are padded with zeros."""
        if self._words is None or self._words[0] != m:
            pad = -(m * self.size) % 8
            tmpl = np.concatenate((np.tile(self.template, m), np.zeros(pad, np.uint8)))
            mask = np.concatenate((np.tile(self.const, m).view(np.uint8) * np.uint8(0xFF),
                                   np.zeros(pad, np.uint8)))
            self._words = (m, tmpl.view('<u8'), mask.view('<u8'), np.empty(len(tmpl) // 8,
                                                                           '<u8'))
        return self._words[1:]

    def _constant_bytes_hold(self, data: np.ndarray, m: int) -> bool:
        tmpl, mask, diff = self._const_words(m)
        whole = len(data) - len(data) % 8
        n = whole // 8
        np.bitwise_xor(data[:whole].view('<u8'), tmpl[:n], out=diff[:n])
        np.bitwise_and(diff[:n], mask[:n], out=diff[:n])
        if n and diff[:n].max():
            return False
        if whole < len(data):
            rest = data[whole:] ^ tmpl.view(np.uint8)[whole:len(data)]
            return not (rest & mask.view(np.uint8)[whole:len(data)]).any()
        return True

    def fill(self, block: RunData) -> tuple[np.ndarray, np.ndarray]:
        """The steps of `block` as a structured array (B,), and their stamps [ns] (`write`)."""
        rows = record_rows(block)
        out = np.empty(len(rows) * self.size, np.uint8)
        ns = self.write(out, rows)
        return out.view(self.dtype), ns

    def read(self, data: np.ndarray) -> tuple[np.ndarray, RunData] | None:
        """Stamps [ns] and signals of a chunk of whole steps in this layout, else None."""
        if len(data) == 0 or len(data) % self.size:
            return None
        m = len(data) // self.size
        if not self._constant_bytes_hold(data, m):
            return None
        stamps = data.view(self.write_dtype)   # sec and nanosec of each topic as one word
        first = stamps['st0']
        for k in range(1, self.n_topics):
            if (stamps[f'st{k}'] != first).any():
                return None
        arr = data.view(self.dtype)
        ns = arr['sec0'].astype(np.int64) * 1_000_000_000 + arr['nsec0']
        return ns, RunData(t=ns / 1e9, **{src: arr[name].copy() for name, src, _ in self.values})


@lru_cache(maxsize=None)
def layout(topic: str) -> TopicLayout:
    """The (cached) `TopicLayout` of `topic`."""
    return TopicLayout(topic)


@lru_cache(maxsize=None)
def wire_layout(topic: str) -> WireLayout:
    """The (cached) `WireLayout` of `topic`'s bag payload: one message per struct call."""
    return WireLayout.from_slots(layout(topic).slots)
