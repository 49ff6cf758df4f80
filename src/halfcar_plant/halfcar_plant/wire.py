"""Fixed-layout CDR payloads: one message encoded or decoded in one struct call (ROS-free).

Every message one topic of the graph carries has the same bytes except the
header stamp and its float64 values: names, frame id and sequence lengths are
fixed per topic (SPEC section 2).  `WireLayout` finds where the stamp and the
values sit by serialising sentinels through a reference serialiser (the
RMW's own, ``rclpy.serialization.serialize_message``, in the nodes; see
`ros_wire`), the technique of ``halfcar_bags.messages.TopicLayout`` (not
imported: halfcar_bringup depends on halfcar_plant, not the other way round, and
the nodes need no rosbags; tests check both give the same bytes).
Encoding then is one ``struct.pack`` of the constant pieces and the variable
fields, and decoding one ``struct.unpack`` plus a comparison of the constant
pieces: a payload another writer laid out differently (another frame id,
names omitted) is not decoded here (`decode` returns None) and goes through
the full deserialiser instead.  rclpy publishes ``bytes`` as a serialized
message, so the nodes skip rclpy's Python-to-C message conversion both ways.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Sequence

NS_PER_S = 1_000_000_000

_SEC, _NSEC = 0x5AA5A55A, 0x3A5A5A5A  # nanosec < 1e9


def sentinels(n: int) -> list[float]:
    """`n` distinct NaN doubles whose 8 bytes cannot occur by accident in a small payload."""
    return [struct.unpack('<d', struct.pack('<Q', 0x7FF5A5A500000000 | ((1 + i) << 8)
                                            | 0x5A))[0] for i in range(n)]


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
    """

    def __init__(self, serialize: Callable[[int, int, list], bytes], n_values: int):
        self.n_values = int(n_values)
        vals = sentinels(self.n_values)
        payload = bytes(serialize(_SEC, _NSEC, vals))
        self.size = len(payload)
        stamp = struct.pack('<iI', _SEC, _NSEC)
        if payload.count(stamp) != 1:
            raise ValueError(f'the stamp sentinel occurs {payload.count(stamp)} times')
        variable = [(payload.index(stamp), 'iI', 8)]
        for v in vals:
            pat = struct.pack('<d', v)
            if payload.count(pat) != 1:
                raise ValueError(f'a value sentinel occurs {payload.count(pat)} times')
            variable.append((payload.index(pat), 'd', 8))
        offsets = [off for off, _, _ in variable]
        if offsets != sorted(offsets):
            raise ValueError('the values are not in payload order after the stamp')
        fmt, template, const_idx, pos = '<', [], [], 0
        for off, code, width in variable:
            if off > pos:
                fmt += f'{off - pos}s'
                const_idx.append(len(template))
                template.append(payload[pos:off])
            fmt += code
            template.extend([0] * len(code))
            pos = off + width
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
        if self.encode(_SEC * NS_PER_S + _NSEC, vals) != payload:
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
