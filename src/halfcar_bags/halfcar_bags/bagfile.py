"""One rosbag2 MCAP file and its metadata.yaml, written through `chunks.BlockWriter`.

`BagFile` registers topics (schema with the full definition, channel with
QoS and type hash), takes blocks of message records, flushes each finished
chunk to the OS, and on `close` writes the ``rosbag2`` metadata record, the
summary and footer (the mcap library's) and metadata.yaml (version 9).
On Linux each flushed chunk is handed to the kernel's writeback at once
(``sync_file_range(SYNC_FILE_RANGE_WRITE)``, asynchronous), so the fsync at
`close` waits for the last chunks only instead of the whole file (0.1-0.2 s
of a 600 s run measured).
"""

from __future__ import annotations

import copy
import ctypes
import os
import sys
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml
from mcap.writer import CompressionType

from halfcar_bags.messages import definition
from halfcar_bags.chunks import BlockWriter

__all__ = ['BagFile', 'rosbag2_info', 'LIBRARY']

LIBRARY = 'halfcar-bag-writer (mcap-python)'
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)  # libyaml when there


def rosbag2_info(file_name: str, topics: list[dict], start: int, end: int,
                 custom_data: Mapping[str, str] | None) -> dict:
    """The ``rosbag2_bagfile_information`` of a one-file MCAP bag (metadata version 9).

    `topics` holds per topic ``name``, ``type``, ``serialization_format``,
    ``offered_qos_profiles`` (list), ``type_description_hash`` and ``message_count``.
    """
    count = sum(t['message_count'] for t in topics)
    duration = max(0, end - start)
    return {
        'version': 9,
        'storage_identifier': 'mcap',
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {k: t[k] for k in (
                'name', 'type', 'serialization_format', 'offered_qos_profiles',
                'type_description_hash')}, 'message_count': t['message_count']}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': 'jazzy',
    }


@lru_cache(maxsize=64)
def _qos_tuple(text: str) -> tuple:
    try:
        qos = yaml.load(text, Loader=_LOADER) if text else []
    except yaml.YAMLError:
        qos = []
    return tuple(qos) if isinstance(qos, list) else ()


@lru_cache(maxsize=1)
def _sync_file_range():
    """libc's ``sync_file_range`` (Linux), or None where there is none."""
    if not sys.platform.startswith('linux'):
        return None
    try:
        fn = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (OSError, AttributeError):
        return None
    fn.argtypes = (ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint)
    fn.restype = ctypes.c_int
    return fn


def start_writeback(fd: int, start: int, end: int) -> bool:
    """Ask the kernel to start writing bytes [start, end) of `fd` to disk, without waiting.

    Returns False where that is not available (the data still reach the disk on fsync).
    """
    fn = _sync_file_range()
    return fn is not None and end > start and fn(fd, start, end - start, 2) == 0  # _WRITE


def _qos_list(text: str) -> list:
    """The QoS list of a channel's ``offered_qos_profiles`` string ([] when unreadable)."""
    return copy.deepcopy(list(_qos_tuple(text)))


class BagFile:
    """``DIR/NAME_0.mcap`` and, on `close`, ``DIR/metadata.yaml`` (a rosbag2 bag).

    Parameters
    ----------
    directory : Path
        Existing directory to write into (the temporary directory of a `BagTarget`).
    name : str
        Bag name; the file is ``NAME_0.mcap``.
    chunk_size : int
        Uncompressed chunk size [bytes]; each finished chunk is flushed to the OS.
    compress : bool
        zstd chunks, at `level` (-3 by default, see `BlockWriter`).
    """

    def __init__(self, directory: Path, name: str, chunk_size: int = 768 * 1024,
                 compress: bool = True, level: int = -3):
        self.directory = Path(directory)
        self.file_name = f'{name}_0.mcap'
        self._stream = (self.directory / self.file_name).open('xb')
        self._written = 0
        self.writer = BlockWriter(self._stream, chunk_size,
                                   CompressionType.ZSTD if compress else CompressionType.NONE,
                                   level, on_chunk=self._chunk_written)
        self.writer.start(profile='ros2', library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self.topics: dict[int, dict] = {}
        self._start, self._end = None, None

    def add_topic(self, topic: str, msgtype: str, *, msgdef: str | None = None,
                  schema_encoding: str = 'ros2msg', qos_text: str = '',
                  type_hash: str | None = None, serialization_format: str = 'cdr') -> int:
        """Register a topic (schema once per type, full definition); return its channel id."""
        w = self.writer
        if msgdef is None:
            msgdef = definition(msgtype)[0]
        if type_hash is None:
            type_hash = definition(msgtype)[1]
        if msgtype not in self._schemas:
            self._schemas[msgtype] = w.outside_chunks(w.register_schema, msgtype,
                                                      schema_encoding, msgdef.encode())
        meta = {'offered_qos_profiles': qos_text, 'topic_type_hash': type_hash}
        cid = w.outside_chunks(w.register_channel, topic, serialization_format,
                               self._schemas[msgtype], meta)
        self.topics[cid] = {'name': topic, 'type': msgtype,
                            'serialization_format': serialization_format,
                            'offered_qos_profiles': _qos_list(qos_text),
                            'type_description_hash': type_hash, 'message_count': 0}
        w.flush()
        return cid

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A metadata record (written at once, outside any chunk)."""
        self.writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._stream.flush()

    def add_block(self, data: bytes, index: Mapping[int, tuple[np.ndarray, np.ndarray]],
                  start: int, end: int) -> None:
        """Message records `data` with their per-channel (log times, offsets in `data`)."""
        self._count(index, start, end)
        self.writer.add_block(data, index, start, end)

    def reserve(self, nbytes: int) -> np.ndarray:
        """`nbytes` (uint8) of the chunk being filled, for message records; then `add_reserved`."""
        return self.writer.reserve(nbytes)

    def add_reserved(self, nbytes: int, index: Mapping[int, tuple[np.ndarray, np.ndarray]],
                     start: int, end: int) -> None:
        """The records filled after `reserve`, with their per-channel (log times, offsets)."""
        self._count(index, start, end)
        self.writer.add_reserved(nbytes, index, start, end)

    def _count(self, index, start: int, end: int) -> None:
        for cid, (t, _) in index.items():
            self.topics[cid]['message_count'] += len(t)
        self._start = start if self._start is None else min(self._start, start)
        self._end = end if self._end is None else max(self._end, end)

    def _chunk_written(self, end: int) -> None:
        """A finished chunk is on the OS (a hard kill keeps it): start writing it to disk."""
        start_writeback(self._stream.fileno(), self._written, end)
        self._written = end

    @property
    def pending(self) -> int:
        """Bytes in the chunk being filled."""
        return self.writer.pending

    def close(self, custom_data: Mapping[str, str] | None = None) -> dict:
        """Write the ``rosbag2`` metadata record, the summary, footer and metadata.yaml."""
        info = rosbag2_info(self.file_name, list(self.topics.values()), self._start or 0,
                            self._end or 0, custom_data)
        text = yaml.dump(info, Dumper=_DUMPER, default_flow_style=False)
        self.writer.flush()
        self.writer.add_metadata('rosbag2', {'serialized_metadata': text})
        self.writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        meta = self.directory / 'metadata.yaml'
        with meta.open('w') as f:  # the same YAML one level down
            f.write('rosbag2_bagfile_information:\n')
            f.writelines('  ' + line + '\n' for line in text.splitlines())
            f.flush()
            os.fsync(f.fileno())
        return info

    def abort(self) -> None:
        """Close the file as it is."""
        self.writer.stop()
        if not self._stream.closed:
            self._stream.close()
