"""Stamps and message checks shared by every node of the graph (ROS-free).

Stamps are integer nanoseconds on the grid ``plant.step_ns``; a message stamp is
anything with ``sec`` and ``nanosec`` (``builtin_interfaces/Time``).
"""

from __future__ import annotations

import math

from halfcar_plant.plant import NS_PER_S
from halfcar_plant.topics import JOINT_NAMES


def stamp_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, ns: int) -> None:
    """Write integer nanoseconds `ns` into a ``builtin_interfaces/Time`` in place."""
    stamp.sec, stamp.nanosec = divmod(ns, NS_PER_S)


def finite_pair(values) -> bool:
    """True when `values` (a message array) holds exactly two finite numbers."""
    return len(values) == 2 and math.isfinite(values[0]) and math.isfinite(values[1])


def pair_names_ok(names) -> bool:
    """JointState names are either omitted or exactly [front, rear]."""
    return len(names) == 0 or tuple(names) == JOINT_NAMES
