"""`mcap.writer.Writer` fed with blocks of message records (`BlockWriter`).

`mcap.writer.Writer` writes the header (profile ``ros2``), schemas,
channels, metadata records, zstd chunks with their CRCs, message indexes,
chunk indexes, statistics, summary offsets and the footer CRC. Its public
`add_message` costs several microseconds per message in Python, so
`BlockWriter` adds entry points for blocks: `add_block` takes message
records already serialised plus their message index as arrays; `reserve` +
`add_reserved` let the recorder serialise straight into the chunk buffer
(no intermediate copy, no join). Each chunk is built in one of two reused byte buffers
(the other is being compressed). It reaches into the writer's chunk builder and statistics (private
in mcap 1.x); when those are not there (another mcap version), it falls
back to `add_message` record by record: slower, the same messages.
Schemas and channels are written before the first chunk, outside it, so a
file cut short by a crash still names its topics. Chunks are compressed and
written by one worker thread while the run goes on (in order), so a hard kill
loses the chunk being filled and at most one in flight.
CRC-32 (chunks and data section) is zlib-ng's when it is installed (the same
polynomial, about 15x faster than zlib's here), else zlib's.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import zstandard
from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex
from mcap.writer import CompressionType, IndexType, Writer

try:
    from zlib_ng.zlib_ng import crc32
except ImportError:  # an optional speed-up: the same checksum
    from zlib import crc32

__all__ = ['BlockWriter', 'crc32']

_REC = struct.Struct('<BQHIQQ')  # message record head: opcode, length, channel, sequence, times
_CHUNK_HEAD = struct.Struct('<BQQQQII')  # chunk record head up to the compression name
_PRIVATE = ('statistics', 'maybe_finalize_chunk', 'record_builder', 'stream', 'enable_crcs',
            'index_types', 'chunk_indices', 'enable_data_crcs', 'data_section_crc')


class _ArrayIndex:
    """A message index record from parts of log times and chunk offsets (arrays)."""

    def __init__(self, channel_id: int, parts):
        self.channel_id = channel_id
        n = sum(len(t) for t, _ in parts)
        self.records = np.empty((n, 2), '<u8')
        i = 0
        for t, off in parts:
            self.records[i:i + len(t), 0] = t
            self.records[i:i + len(t), 1] = off
            i += len(t)

    def write(self, stream: RecordBuilder) -> None:
        pairs = self.records.tobytes()
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(pairs))
        stream.write(pairs)
        stream.finish_record()


class _BlockChunkBuilder(ChunkBuilder):
    """The writer's chunk builder: records in a reused byte buffer, indexes as arrays.

    Two buffers alternate: `end` hands out a view of the current one and
    `reset` switches to the other, whose chunk the writer has written by then
    (`BlockWriter` drains the chunk in flight before it finalises the next).
    """

    def __init__(self, capacity: int = 0) -> None:  # noqa: D107 - see the class
        self._buffers = [np.empty(capacity, np.uint8), np.empty(capacity, np.uint8)]
        self._current = 0
        self.reset()

    @property
    def count(self) -> int:
        return self._size

    @property
    def message_indices(self) -> dict[int, _ArrayIndex]:
        return {cid: _ArrayIndex(cid, parts) for cid, parts in sorted(self._index.items())}

    def end(self) -> memoryview:
        return memoryview(self._buffers[self._current])[:self._size]

    def reserve(self, nbytes: int) -> np.ndarray:
        """The next `nbytes` of the buffer (uint8), to be filled, then `add_reserved`."""
        need = self._size + nbytes
        buf = self._buffers[self._current]
        if need > len(buf):
            grown = np.empty(max(need, 2 * len(buf)), np.uint8)
            grown[:self._size] = buf[:self._size]
            self._buffers[self._current] = buf = grown
        return buf[self._size:need]

    def _append_record(self, record) -> None:
        rb = RecordBuilder()
        record.write(rb)
        self.add_block(rb.end(), {}, 0, 0, 0)

    def add_channel(self, channel) -> None:
        self._append_record(channel)

    def add_schema(self, schema) -> None:
        self._append_record(schema)

    def add_message(self, message) -> None:
        rb = RecordBuilder()
        message.write(rb)
        t = np.array([message.log_time], np.uint64)
        self.add_block(rb.end(), {message.channel_id: (t, np.zeros(1, np.uint64))},
                       message.log_time, message.log_time, 1)

    def add_block(self, data, index, start: int, end: int, n: int) -> None:
        """Append records `data` (bytes-like); `index` maps channel -> (log times, offsets)."""
        view = memoryview(data).cast('B')
        self.reserve(view.nbytes)[:] = np.frombuffer(view, np.uint8)
        self.add_reserved(view.nbytes, index, start, end, n)

    def add_reserved(self, nbytes: int, index, start: int, end: int, n: int) -> None:
        """Take the `nbytes` filled after `reserve` as records, with their `index`."""
        base = np.uint64(self._size)
        self._size += nbytes
        for cid, (t, off) in index.items():
            self._index.setdefault(cid, []).append((t, np.asarray(off, np.uint64) + base))
        if n == 0:
            return
        if self.num_messages == 0:
            self.message_start_time, self.message_end_time = start, end
        else:
            self.message_start_time = min(self.message_start_time, start)
            self.message_end_time = max(self.message_end_time, end)
        self.num_messages += n

    def reset(self) -> None:
        self._current = 1 - getattr(self, '_current', 1)
        self._size = 0
        self._index: dict[int, list] = {}
        self.message_start_time = 0
        self.message_end_time = 0
        self.num_messages = 0


class BlockWriter(Writer):
    """`mcap.writer.Writer` with `add_block` (see the module docstring).

    `on_chunk(end)`, when given, is called (in the worker thread) after each chunk and its
    message indexes reached the stream, with the stream offset they end at.
    """

    def __init__(self, stream, chunk_size: int, compression: CompressionType, level: int = -3,
                 pipeline: bool = True, on_chunk=None):
        super().__init__(stream, chunk_size=chunk_size, compression=compression)
        self.bulk = (isinstance(getattr(self, '_Writer__chunk_builder', None), ChunkBuilder)
                     and all(hasattr(self, '_Writer__' + a) for a in _PRIVATE)
                     and hasattr(Writer, '_Writer__flush'))
        self._inflight = None
        self._pool = None
        self._on_chunk = on_chunk
        self.written_chunks = 0
        if self.bulk:
            self._Writer__chunk_builder = _BlockChunkBuilder(chunk_size + (64 << 10))
            self._zstd = (zstandard.ZstdCompressor(level=level)
                          if compression == CompressionType.ZSTD else None)
            if pipeline:
                self._pool = ThreadPoolExecutor(1, thread_name_prefix='bag-zstd')

    def _Writer__finalize_chunk(self):
        """The library's chunk finalisation, with our zstd level, in a worker thread.

        mcap 1.x compresses every chunk at zstd level 3 with a new compressor;
        level -3 (zstd's fast mode) is about three times as fast on a run's chunks
        for a file about 5 % larger (docs/bags.md). One worker thread compresses
        the chunk, takes its CRC and writes it with its message indexes while the
        run goes on; chunks are taken in order, so they reach the file in order.
        The next chunk is finished only after the one in flight was written (its
        buffer is then free again). Only used when `bulk`; else the library's own.
        """
        if not self.bulk:
            return Writer._Writer__finalize_chunk(self)
        self._drain()
        builder = self._Writer__chunk_builder
        if not builder or builder.num_messages == 0:
            return
        self._Writer__statistics.chunk_count += 1
        data = builder.end()
        meta = (builder.message_start_time, builder.message_end_time, builder.message_indices)
        builder.reset()
        if self._pool is not None:
            self._inflight = self._pool.submit(self._write_chunk, data, meta)
        else:
            self._write_chunk(data, meta)

    def _drain(self) -> None:
        """Wait until the chunk in flight is on the stream (its error, if any, raised here)."""
        if self._inflight is not None:
            job, self._inflight = self._inflight, None
            job.result()

    def _write_chunk(self, data, meta) -> None:
        """Compress `data`, then write the chunk, its message indexes and chunk index entry."""
        t0, t1, indices = meta
        packed = self._zstd.compress(data) if self._zstd is not None else data
        crc = crc32(data) if self._Writer__enable_crcs else 0
        compression = 'zstd' if self._zstd is not None else ''
        rb, stream = self._Writer__record_builder, self._Writer__stream
        self._Writer__flush()
        start = stream.tell()
        # The bytes of `Chunk.write`, without copying the data through the record builder.
        name = compression.encode()
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, _CHUNK_HEAD.size - 9 + len(name) + 8 + len(packed),
                                t0, t1, len(data), crc, len(name)) + name + struct.pack(
                                    '<Q', len(packed))
        for part in (head, packed):
            if self._Writer__enable_data_crcs:
                self._Writer__data_section_crc = crc32(part, self._Writer__data_section_crc)
            stream.write(part)
        index = ChunkIndex(message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
                           chunk_length=len(head) + len(packed), message_index_offsets={},
                           message_index_length=0, compression=compression,
                           compressed_size=len(packed), uncompressed_size=len(data))
        index_start = stream.tell()
        if self._Writer__index_types & IndexType.MESSAGE:
            for cid, mi in indices.items():
                index.message_index_offsets[cid] = index_start + rb.count
                mi.write(rb)
        index.message_index_length = rb.count
        self._Writer__flush()
        self._Writer__chunk_indices.append(index)
        self.written_chunks += 1
        if self._on_chunk is not None:
            stream.flush()
            self._on_chunk(stream.tell())

    def _Writer__flush(self):
        """The library's flush of its record builder, with `crc32` for the data section CRC."""
        if not getattr(self, 'bulk', False):
            return Writer._Writer__flush(self)
        data = self._Writer__record_builder.end()
        if self._Writer__enable_data_crcs:
            self._Writer__data_section_crc = crc32(data, self._Writer__data_section_crc)
        self._Writer__stream.write(data)

    def flush(self):
        """Finish the chunk in progress, write it and flush the stream."""
        if self.bulk:
            self._Writer__finalize_chunk()
            self._drain()
        super().flush()

    def finish(self):
        """Write the last chunks, the summary and the footer; stop the worker thread."""
        if self.bulk:
            self._Writer__finalize_chunk()
            self._drain()
        super().finish()
        self.stop()

    def add_metadata(self, name, data):
        """A metadata record, after the chunk in flight."""
        self._drain()
        super().add_metadata(name, data)

    def stop(self) -> None:
        """Stop the worker thread (idempotent; a chunk still in flight is dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def outside_chunks(self, register, *args):
        """Call `register` (a schema or channel) so that its record goes before the chunk."""
        if not self.bulk:
            return register(*args)
        self._drain()
        builder, self._Writer__chunk_builder = self._Writer__chunk_builder, None
        try:
            return register(*args)
        finally:
            self._Writer__chunk_builder = builder

    @property
    def chunk_count(self) -> int:
        """Chunks on the stream so far (-1 when unknown, in the fallback)."""
        return self.written_chunks if self.bulk else -1

    @property
    def pending(self) -> int:
        """Bytes in the chunk being filled."""
        return self._Writer__chunk_builder.count if self.bulk else 0

    def add_block(self, data: bytes, index: Mapping[int, tuple[np.ndarray, np.ndarray]],
                  start: int, end: int) -> None:
        """Add the message records `data` with their `index` (log times, offsets in `data`)."""
        if not self.bulk:
            self._add_one_by_one(data)
            return
        view = memoryview(data).cast('B')
        self.reserve(view.nbytes)[:] = np.frombuffer(view, np.uint8)
        self.add_reserved(view.nbytes, index, start, end)

    def reserve(self, nbytes: int) -> np.ndarray:
        """`nbytes` (uint8) to fill with message records, then pass to `add_reserved`."""
        if not self.bulk:
            self._reserved = np.empty(nbytes, np.uint8)
            return self._reserved
        return self._Writer__chunk_builder.reserve(nbytes)

    def add_reserved(self, nbytes: int, index: Mapping[int, tuple[np.ndarray, np.ndarray]],
                     start: int, end: int) -> None:
        """Add the `nbytes` of records filled after `reserve`, with their `index`."""
        if not self.bulk:
            self._add_one_by_one(self._reserved[:nbytes].tobytes())
            return
        n = sum(len(t) for t, _ in index.values())
        st = self._Writer__statistics
        st.message_start_time = start if st.message_count == 0 else min(
            st.message_start_time, start)
        st.message_end_time = max(st.message_end_time, end)
        for cid, (t, _) in index.items():
            st.channel_message_counts[cid] += len(t)
        st.message_count += n
        self._Writer__chunk_builder.add_reserved(nbytes, index, start, end, n)
        self._Writer__maybe_finalize_chunk()

    def _add_one_by_one(self, data: bytes) -> None:
        pos, view = 0, memoryview(data)
        while pos < len(data):
            _, length, cid, seq, log, pub = _REC.unpack_from(data, pos)
            self.add_message(cid, log, bytes(view[pos + _REC.size:pos + 9 + length]), pub, seq)
            pos += 9 + length
