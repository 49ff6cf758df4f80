"""The recorded topics of SPEC section 2 and their joint names.

Standard library only: the launch file, the nodes, the bags and the live view all read
their topic names, types and joint names here.
"""

from __future__ import annotations

import types
from typing import Mapping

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
