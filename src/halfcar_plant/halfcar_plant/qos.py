"""Graph-wide QoS: one profile for every topic, with a queue matched to the rate.

Reliable keep-last (SPEC section 2) with a depth of `QUEUE_DEPTH` samples: a
reliable writer drops its oldest unacknowledged sample when its history is
full, so keep-last 10 loses messages at 1 kHz as soon as a reader (the bag
recorder) falls 10 ms behind.  `QUEUE_DEPTH` is one second of samples at the
highest rate.  The recorder gets the same profile through
`recorder_overrides` (``ros2 bag record --qos-profile-overrides-path``).
The numbers here are ROS-free; ``lean_loop.topic_qos`` builds the rclpy profile.
"""

from __future__ import annotations

QUEUE_DEPTH = 2000
"""Samples kept by every writer and reader of the graph (2 s at 1 kHz)."""


def recorder_overrides(topics, depth: int = QUEUE_DEPTH) -> dict:
    """``ros2 bag record --qos-profile-overrides-path`` content for `topics` (full names)."""
    profile = {'history': 'keep_last', 'depth': depth, 'reliability': 'reliable',
               'durability': 'volatile'}
    return {topic: dict(profile) for topic in topics}
