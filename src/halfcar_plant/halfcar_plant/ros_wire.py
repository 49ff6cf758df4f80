"""The graph's `WireLayout`s built with the RMW's own serialiser, and raw message helpers.

The layouts come from ``rclpy.serialization.serialize_message`` of the very
messages the nodes used to publish (JointState with names [front, rear] or the
state names and an empty frame id, AccelStamped in frame ``body``, Clock), so
the bytes published raw are the RMW's bytes by construction; tests check them
against the bag writer's reference serialiser too (tests/test_ros_nodes.py).
"""

from __future__ import annotations

from functools import lru_cache

from geometry_msgs.msg import AccelStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from halfcar_plant.topics import ACCEL_FRAME_ID, FIELDS, JOINT_FRAME_ID, JOINT_STATE_TOPICS
from halfcar_plant.wire import WireLayout

__all__ = ['joint_state', 'accel', 'clock', 'deserialize_message', 'JointState', 'Clock']


@lru_cache(maxsize=None)
def joint_state(names: tuple[str, ...], fields: tuple[str, ...]) -> WireLayout:
    """Layout of a JointState with `names`, frame id `JOINT_FRAME_ID` and `fields` filled.

    The values are the arrays of `fields` one after the other, in the message's
    order (position, velocity, effort).
    """
    n = len(names)

    def serialize(sec, nsec, values):
        msg = JointState(name=list(names))
        msg.header.frame_id = JOINT_FRAME_ID
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        for k, field in enumerate(fields):
            setattr(msg, field, values[k * n:(k + 1) * n])
        return serialize_message(msg)

    return WireLayout(serialize, n * len(fields))


@lru_cache(maxsize=None)
def accel() -> WireLayout:
    """Layout of ``body/accel``: AccelStamped in `ACCEL_FRAME_ID`; values [heave, pitch]."""

    def serialize(sec, nsec, values):
        msg = AccelStamped()
        msg.header.frame_id = ACCEL_FRAME_ID
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        msg.accel.linear.z, msg.accel.angular.y = values
        return serialize_message(msg)

    return WireLayout(serialize, 2)


@lru_cache(maxsize=None)
def clock() -> WireLayout:
    """Layout of ``/clock`` (rosgraph_msgs/Clock): a stamp and no values."""

    def serialize(sec, nsec, values):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nsec
        return serialize_message(msg)

    return WireLayout(serialize, 0)


def layout(topic: str) -> WireLayout:
    """The layout of `topic` (relative name, or ``/clock``)."""
    if topic == '/clock':
        return clock()
    if topic == 'body/accel':
        return accel()
    if topic in JOINT_STATE_TOPICS:
        return joint_state(FIELDS[topic].names, FIELDS[topic].arrays)
    raise KeyError(f'{topic} is not a topic of the graph')
