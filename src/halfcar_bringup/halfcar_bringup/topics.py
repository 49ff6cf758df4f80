"""The recorded topics of SPEC section 2 and their joint names.

Its own module, with no bag library behind it, so that the launch file and
``halfcar_composed --write-params`` need only the standard library for them.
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
STATE_NAMES = ('heave', 'pitch', 'wheel_front', 'wheel_rear')
