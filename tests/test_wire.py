"""`halfcar_plant.wire.WireLayout` against the bag writer's reference serialiser (ROS-free).

The nodes publish payloads encoded by `WireLayout` (built there from the RMW's own
serialiser, checked in test_ros_nodes.py); here the layout is built from rosbags'
``serialize_cdr`` (`halfcar_bags.messages.serialize`), the reference of every bag, and every
encoded payload must equal it byte for byte; decoding must give the values back and
refuse (None) any payload laid out otherwise.
"""

from __future__ import annotations

import math
import random
import struct

import pytest

from halfcar_bags import messages as bag_layout
from halfcar_plant.topics import TOPICS
from halfcar_plant.wire import NS_PER_S, WireLayout


def reference_layout(topic: str) -> WireLayout:
    return WireLayout(lambda sec, nsec, values: bag_layout.serialize(
        topic, sec * NS_PER_S + nsec, values), bag_layout.n_values(topic))


@pytest.mark.parametrize('topic', list(TOPICS))
def test_encode_equals_the_reference_serialiser(topic):
    lay = reference_layout(topic)
    rng = random.Random(7)
    stamps = [0, 1, NS_PER_S - 1, NS_PER_S, 59_999 * 1_000_000, 2**31 * NS_PER_S - 1]
    for ns in stamps + [rng.randrange(0, 10**13) for _ in range(20)]:
        values = [rng.choice([rng.gauss(0.0, 1e3), 0.0, -0.0, 1e-310, math.inf, math.nan])
                  for _ in range(lay.n_values)]
        data = lay.encode(ns, values)
        assert data == bag_layout.serialize(topic, ns, values)
        got_ns, got = lay.decode(data)
        assert got_ns == ns
        assert struct.pack(f'<{len(got)}d', *got) == struct.pack(f'<{len(values)}d', *values)


def test_decode_refuses_another_layout():
    lay = reference_layout('road/profile')
    good = bag_layout.serialize('road/profile', 5 * 10**6, [1.0, 2.0, 3.0, 4.0])
    assert lay.decode(good) is not None
    assert lay.decode(good[:-8]) is None                      # another length
    assert lay.decode(good.replace(b'front', b'frOnt')) is None  # other names, same length
    other = reference_layout('actuator/force')
    assert other.decode(good) is None


def test_encode_needs_every_value():
    lay = reference_layout('actuator/force')
    with pytest.raises(ValueError):
        lay.encode(0, [1.0])


def test_a_serialiser_the_layout_cannot_reproduce_is_refused():
    def swapped(sec, nsec, values):  # values written in reverse: not in payload order
        return struct.pack('<4xiI2d', sec, nsec, *reversed(values))

    with pytest.raises(ValueError, match='payload order'):
        WireLayout(swapped, 2)

    def twice(sec, nsec, values):
        return struct.pack('<4xiI3d', sec, nsec, values[0], values[0], values[1])

    with pytest.raises(ValueError, match='occurs 2 times'):
        WireLayout(twice, 2)
