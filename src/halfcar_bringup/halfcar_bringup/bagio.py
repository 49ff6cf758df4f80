"""Bag I/O, kept importable under its old name until the merge.

Writing is `bag_writer`, reading `bag_reader`, recovery `bag_recover`, the
shared message layout `bag_layout`; see docs/bags.md.
"""

from .bag_layout import (ACCEL_FRAME_ID, JOINT_FRAME_ID, JOINT_NAMES, JS_FIELDS, STATE_NAMES,
                         TOPICS, BagError, BagWarning, bag_file_name, n_values, qos_profiles,
                         serialize, typestore)
from .bag_reader import iter_blocks, iter_messages, read_bag, read_metadata
from .bag_writer import BagRecorder

__all__ = ['TOPICS', 'JOINT_NAMES', 'STATE_NAMES', 'ACCEL_FRAME_ID', 'JOINT_FRAME_ID',
           'JS_FIELDS', 'BagError', 'BagWarning', 'BagRecorder', 'bag_file_name', 'n_values',
           'qos_profiles', 'serialize', 'typestore', 'iter_blocks', 'iter_messages', 'read_bag',
           'read_metadata']
