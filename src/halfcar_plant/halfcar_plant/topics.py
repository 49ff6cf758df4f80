"""The recorded topics of SPEC section 2: names, types, joint names, and which values each holds.

Standard library only: the launch file, the nodes, the bags and the live view all read
their topic names, types, frame ids and fields here.
"""

from __future__ import annotations

import types
from typing import Mapping, NamedTuple

TOPICS: Mapping[str, str] = types.MappingProxyType({
    'road/profile': 'sensor_msgs/msg/JointState',
    'body/accel': 'geometry_msgs/msg/AccelStamped',
    'body/corners': 'sensor_msgs/msg/JointState',
    'suspension/deflection': 'sensor_msgs/msg/JointState',
    'tyre/load': 'sensor_msgs/msg/JointState',
    'state': 'sensor_msgs/msg/JointState',
    'actuator/force': 'sensor_msgs/msg/JointState',
})
"""The recorded topics (SPEC section 2), relative name -> ROS type, in recording order."""

JOINT_NAMES = ('front', 'rear')
"""Joint names of every pair topic (``[front, rear]``)."""
STATE_JOINTS = ('heave', 'pitch', 'wheel_front', 'wheel_rear')
"""Joint names of ``state``: the four coordinates (not `halfcar_plant.model.STATE_NAMES`, the
eight state symbols)."""

ACCEL_FRAME_ID = 'body'
"""frame_id of ``body/accel`` (SPEC section 2)."""
JOINT_FRAME_ID = ''
"""frame_id of every JointState: empty, the ROS convention for joint states."""


class Fields(NamedTuple):
    """Which message fields of one topic carry which `RunData` fields, in payload order."""

    names: tuple[str, ...]
    """joint names of a JointState; () for ``body/accel``"""
    arrays: tuple[str, ...]
    """the JointState arrays filled (the others are empty), or the AccelStamped components"""
    sources: tuple[str, ...]
    """the `RunData` field each of `arrays` holds"""

    @property
    def width(self) -> int:
        """Values per entry of `arrays`: one per joint, 1 for ``body/accel``."""
        return len(self.names) or 1

    @property
    def n_values(self) -> int:
        """Float64 values one message carries."""
        return self.width * len(self.arrays)


FIELDS: Mapping[str, Fields] = types.MappingProxyType({
    'road/profile': Fields(JOINT_NAMES, ('position', 'velocity'), ('road', 'road_rate')),
    'body/accel': Fields((), ('accel.linear.z', 'accel.angular.y'), ('heave_acc', 'pitch_acc')),
    'body/corners': Fields(JOINT_NAMES, ('position', 'velocity', 'effort'),
                           ('corner_pos', 'corner_vel', 'corner_acc')),
    'suspension/deflection': Fields(JOINT_NAMES, ('position', 'velocity'),
                                    ('deflection', 'deflection_rate')),
    'tyre/load': Fields(JOINT_NAMES, ('position', 'effort'), ('tyre_deflection', 'tyre_load')),
    'state': Fields(STATE_JOINTS, ('position', 'velocity'), ('position', 'velocity')),
    'actuator/force': Fields(JOINT_NAMES, ('effort',), ('force',)),
})
"""Topic -> its `Fields` (SPEC section 2): the one table of what each recorded topic holds."""

JOINT_STATE_TOPICS = tuple(t for t, msgtype in TOPICS.items()
                           if msgtype == 'sensor_msgs/msg/JointState')
"""The JointState topics, in recording order."""
