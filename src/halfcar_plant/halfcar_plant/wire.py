"""Fixed-layout CDR payloads: where the stamp and values sit, and one-call encode/decode (ROS-free).

Every message one topic of the graph carries has the same bytes except the
header stamp and its float64 values: names, frame id and sequence lengths are
fixed per topic (SPEC section 2).  `Slots` finds where the stamp and the
values sit in a *sentinel payload*: one message with `SENTINEL_STAMP` and
`sentinels` serialised by a reference serialiser (the RMW's own,
``rclpy.serialization.serialize_message``, in the nodes, see `ros_wire`;
rosbags' ``serialize_cdr`` in the bags, `halfcar_bags.messages`).  This is the
one implementation of that templating: `WireLayout` here, the bags' numpy
layouts (`halfcar_bags.messages.TopicLayout`) and the live view build on it.

`WireLayout` encodes one message in one ``struct.pack`` of the constant pieces
and the variable fields, and decodes one in one ``struct.unpack`` plus a
comparison of the constant pieces: a payload another writer laid out
differently (another frame id, names omitted) is not decoded here (`decode`
returns None) and goes through the full deserialiser instead.  rclpy publishes
``bytes`` as a serialized message, so the nodes skip rclpy's Python-to-C
message conversion both ways.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Sequence

NS_PER_S = 1_000_000_000

SENTINEL_STAMP = (0x5AA5A55A, 0x3A5A5A5A)
"""(sec, nanosec) of a sentinel payload (nanosec < 1e9)."""


def sentinels(n: int) -> list[float]:
    """`n` distinct NaN doubles whose 8 bytes cannot occur by accident in a small payload."""
    return [struct.unpack('<d', struct.pack('<Q', 0x7FF5A5A500000000 | ((1 + i) << 8)
                                            | 0x5A))[0] for i in range(n)]


def sentinel_payload(serialize: Callable[[int, int, list], bytes], n_values: int) -> bytes:
    """The payload `serialize` (sec, nanosec, values) -> bytes makes of the sentinels."""
    sec, nsec = SENTINEL_STAMP
    return bytes(serialize(sec, nsec, sentinels(n_values)))


class Slots:
    """Where the stamp and the `n_values` float64 values sit in a topic's payload.

    Parameters
    ----------
    payload : bytes
        The topic's sentinel payload (`sentinel_payload`).
    n_values : int
        Number of float64 values the message carries, in payload order.

    Attributes
    ----------
    size : int
        Payload length [bytes].
    stamp : int
        Offset of ``header.stamp`` (int32 sec, uint32 nanosec).
    values : tuple of int, length n_values
        Offset of each value, increasing, all after the stamp.
    payload : bytes
        The sentinel payload itself (its other bytes are the constant ones).

    Raises ValueError when a sentinel does not occur exactly once or the values are
    not in payload order after the stamp.
    """

    def __init__(self, payload: bytes, n_values: int):
        self.payload = bytes(payload)
        self.size = len(self.payload)
        stamp = struct.pack('<iI', *SENTINEL_STAMP)
        if self.payload.count(stamp) != 1:
            raise ValueError(f'the stamp sentinel occurs {self.payload.count(stamp)} times')
        self.stamp = self.payload.index(stamp)
        values = []
        for v in sentinels(n_values):
            pat = struct.pack('<d', v)
            if self.payload.count(pat) != 1:
                raise ValueError(f'a value sentinel occurs {self.payload.count(pat)} times')
            values.append(self.payload.index(pat))
        offsets = [self.stamp, *values]
        if offsets != sorted(offsets):
            raise ValueError('the values are not in payload order after the stamp')
        self.values = tuple(values)


def _getter(idx: Sequence[int]):
    if not idx:
        return lambda fields: ()
    if len(idx) == 1:
        i = idx[0]
        return lambda fields: (fields[i],)
    return operator.itemgetter(*idx)


class WireLayout:
    """The fixed byte layout of one topic's payload: stamp, `n_values` float64, constants.

    Parameters
    ----------
    serialize : callable (sec, nanosec, values) -> bytes
        The reference serialiser of one message of the topic (CDR with its
        4-byte encapsulation header).
    n_values : int
        Number of float64 values the message carries, in payload order.

    `from_slots` builds one from a sentinel payload already at hand.
    """

    def __init__(self, serialize: Callable[[int, int, list], bytes], n_values: int):
        self._build(Slots(sentinel_payload(serialize, n_values), n_values))

    @classmethod
    def from_slots(cls, slots: Slots) -> 'WireLayout':
        """The layout of the payload `slots` describes."""
        self = cls.__new__(cls)
        self._build(slots)
        return self

    def _build(self, slots: Slots) -> None:
        payload = slots.payload
        self.n_values = len(slots.values)
        self.size = slots.size
        fmt, template, const_idx, pos = '<', [], [], 0
        for off, code in [(slots.stamp, 'iI')] + [(off, 'd') for off in slots.values]:
            if off > pos:
                fmt += f'{off - pos}s'
                const_idx.append(len(template))
                template.append(payload[pos:off])
            fmt += code
            template.extend([0] * len(code))
            pos = off + 8
        if pos < self.size:
            fmt += f'{self.size - pos}s'
            const_idx.append(len(template))
            template.append(payload[pos:])
        self.struct = struct.Struct(fmt)
        var_idx = [i for i in range(len(template)) if i not in const_idx]
        self._sec, self._nsec = var_idx[0], var_idx[1]
        self._value_idx = var_idx[2:]
        self._args = template
        self._consts_of = _getter(const_idx)
        self._values_of = _getter(self._value_idx)
        self._consts = self._consts_of(template)
        sec, nsec = SENTINEL_STAMP
        if self.encode(sec * NS_PER_S + nsec, sentinels(self.n_values)) != payload:
            raise ValueError('the layout does not reproduce the reference payload')

    def encode(self, ns: int, values) -> bytes:
        """The payload stamped `ns` [ns] carrying `values` (`n_values` floats, payload order)."""
        args = self._args
        args[self._sec], args[self._nsec] = divmod(ns, NS_PER_S)
        for i, v in zip(self._value_idx, values, strict=True):
            args[i] = v
        return self.struct.pack(*args)

    def decode(self, data: bytes):
        """(stamp [ns], values tuple) of a payload in this layout; None if laid out otherwise."""
        if len(data) != self.size:
            return None
        fields = self.struct.unpack(data)
        if self._consts_of(fields) != self._consts:
            return None
        return fields[self._sec] * NS_PER_S + fields[self._nsec], self._values_of(fields)
