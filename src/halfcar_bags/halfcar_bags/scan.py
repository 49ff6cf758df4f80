"""A forward scan of an MCAP file that survives damage: chunk by chunk, bounded memory.

Yields each complete, CRC-checked chunk with the byte offsets of its message
records per channel, found from the chunk's message indexes with numpy when
they tile the chunk exactly, else by walking its records. A chunk that fails
its CRC or does not decompress is skipped; a record whose length runs past
the end (truncation, a flipped length) ends the scan, or, when the file's
summary is intact, the scan resumes at the next chunk the summary lists.
Every such event is kept in `damage` as ``(byte offset, what was lost)``.
Schemas and channels come from the summary when its CRC holds, else from
the records met on the way (a file cut short by a crash has no summary).
"""

from __future__ import annotations

import struct
import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from halfcar_bags.messages import BagError

__all__ = ['McapScan', 'Chunk', 'MAGIC']

MAGIC = b'\x89MCAP0\r\n'
_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _MSG_INDEX = 0x03, 0x04, 0x05, 0x06, 0x07
_FOOTER, _CHUNK_INDEX, _METADATA, _DATA_END = 0x02, 0x08, 0x0C, 0x0F
_MAX_OP = 0x10
_MAX_CHUNK = 1 << 28  # uncompressed chunk bytes accepted (a flipped size must not eat memory)


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    if pos + 4 + n > len(buf):
        raise ValueError('string runs past its record')
    return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _string_map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    end, pos, out = pos + 4 + n, pos + 4, {}
    if end > len(buf):
        raise ValueError('map runs past its record')
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


@dataclass
class Chunk:
    """One good chunk: its decompressed records and per channel the message record offsets."""

    offset: int
    data: np.ndarray
    messages: dict[int, np.ndarray]
    """channel id -> start offsets of its message records in `data`"""
    lengths: dict[int, np.ndarray]
    """channel id -> those records' length fields (record size - 9)"""


@dataclass
class McapScan:
    """Scan state of one MCAP file (see the module docstring)."""

    path: Path
    schemas: dict[int, tuple[str, str, str]] = field(default_factory=dict)
    """schema id -> (name, encoding, definition)"""
    channels: dict[int, dict] = field(default_factory=dict)
    """channel id -> {topic, schema_id, encoding, metadata}"""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    damage: list[tuple[int, str]] = field(default_factory=list)
    summary_ok: bool = False
    closed: bool = False
    """the file has a data-end record (a writer finished it)"""

    def __post_init__(self):
        self.path = Path(self.path)
        self._chunk_offsets: list[int] = []
        self._summary_channels: dict[int, dict] = {}

    # -- records
    def _record(self, op: int, body, offset: int, summary: bool = False) -> None:
        try:
            if op == _SCHEMA:
                (sid,) = struct.unpack_from('<H', body, 0)
                name, p = _string(body, 2)
                enc, p = _string(body, p)
                (n,) = struct.unpack_from('<I', body, p)
                self.schemas.setdefault(sid, (name, enc, bytes(body[p + 4:p + 4 + n]).decode()))
            elif op == _CHANNEL:
                cid, sid = struct.unpack_from('<HH', body, 0)
                topic, p = _string(body, 4)
                enc, p = _string(body, p)
                meta, _ = _string_map(body, p)
                ch = {'topic': topic, 'schema_id': sid, 'encoding': enc, 'metadata': meta}
                if summary:
                    self._summary_channels[cid] = ch
                elif cid in self._summary_channels and self._summary_channels[cid] != ch:
                    self.damage.append((offset, f'channel record {cid} differs from the summary '
                                                '(used the summary)'))
                self.channels.setdefault(cid, ch)
            elif op == _METADATA:
                name, p = _string(body, 0)
                meta, _ = _string_map(body, p)
                self.metadata[name] = meta
            elif op == _CHUNK_INDEX and summary:
                (start,) = struct.unpack_from('<Q', body, 16)
                self._chunk_offsets.append(start)
        except (struct.error, ValueError, UnicodeDecodeError):
            self.damage.append((offset, f'unreadable record (opcode {op:#04x})'))

    def _read_summary(self, f, size: int) -> None:
        """Schemas, channels and chunk offsets from the summary, if its CRC holds."""
        if size < 8 + 9 + 20 + 8:
            return
        f.seek(size - 8 - 29)
        tail = f.read(29 + 8)
        if tail[29:] != MAGIC:
            return
        op, length, start, _, crc = struct.unpack_from('<BQQQI', tail, 0)
        if op != _FOOTER or length != 20 or not 8 < start < size - 37:
            self.damage.append((size - 37, 'footer damaged (summary not used)'))
            return
        f.seek(start)
        summary = f.read(size - 37 - start)
        if crc and zlib.crc32(tail[:25], zlib.crc32(summary)) != crc:
            self.damage.append((start, 'summary failed its CRC (not used)'))
            return
        pos, records = 0, []
        while pos + 9 <= len(summary):
            sop, slen = struct.unpack_from('<BQ', summary, pos)
            if pos + 9 + slen > len(summary):
                break
            records.append((sop, memoryview(summary)[pos + 9:pos + 9 + slen], start + pos))
            pos += 9 + slen
        for sop, body, off in records:
            self._record(sop, body, off, summary=True)
        self.summary_ok = True

    # -- chunks
    @staticmethod
    def _inflate(body, offset: int, state: dict):
        """(decompressed and CRC-checked records of a chunk record, None) or (None, what
        went wrong). Runs in the scan's worker thread: touches no scan state."""
        try:
            t0, t1, usize, crc = struct.unpack_from('<QQQI', body, 0)
            comp, p = _string(body, 28)
            (csize,) = struct.unpack_from('<Q', body, p)
            payload = memoryview(body)[p + 8:p + 8 + csize]
            if len(payload) != csize or usize > _MAX_CHUNK:
                raise ValueError('size fields out of range')
            if comp == 'zstd':
                if 'zstd' not in state:
                    import zstandard
                    state['zstd'] = zstandard.ZstdDecompressor()
                raw = state['zstd'].decompress(payload, max_output_size=usize)
            elif comp == 'lz4':
                import lz4.frame
                raw = lz4.frame.decompress(payload)
            elif comp == '':
                raw = bytes(payload)
            else:
                raise ValueError(f'compression {comp!r}')
            if len(raw) != usize:
                raise ValueError('size mismatch')
            if crc and zlib.crc32(raw) != crc:
                raise ValueError('CRC mismatch')
        except Exception as exc:  # noqa: BLE001 - any failure of this chunk is damage
            span = ''
            try:
                span = f', log time {t0 / 1e9:.3f}-{t1 / 1e9:.3f} s'
            except NameError:
                pass
            text = (str(exc).splitlines() or [''])[0]
            if type(exc) is not ValueError:
                text = f'{type(exc).__name__}: {text}'
            return None, f'chunk lost ({text}{span})'
        return raw, None

    @staticmethod
    def _periodic(buf: np.ndarray, index: dict[int, np.ndarray]):
        """Offsets and lengths when the chunk repeats one layout of one message per channel.

        That is how this project writes a chunk (whole steps); checked on every
        record: each index against its arithmetic progression, and the eleven
        header bytes of every record (opcode, length, channel id) in one gather.
        None when it does not hold.
        """
        first = sorted((int(o[0]), cid) for cid, o in index.items() if len(o))
        if not first or first[0][0] != 0 or len(first) != len(index):
            return None
        m = len(index[first[0][1]])
        period = int(index[first[0][1]][1] - index[first[0][1]][0]) if m > 1 else len(buf)
        if period <= 0 or m * period != len(buf):
            return None
        starts = [o for o, _ in first] + [period]
        lengths = [starts[k + 1] - o - 9 for k, (o, _) in enumerate(first)]
        if min(lengths) < 22 or any(len(index[cid]) != m for _, cid in first):
            return None
        expected = np.stack([index[cid] - o for o, cid in first])
        if np.any(expected != period * np.arange(m)):
            return None
        head = b''.join(struct.pack('<BQH', _MESSAGE, n, cid)
                        for (_, cid), n in zip(first, lengths))
        cols = np.concatenate([np.arange(o, o + 11) for o, _ in first])
        if not np.array_equal(buf.reshape(m, period)[:, cols],
                              np.broadcast_to(np.frombuffer(head, np.uint8), (m, cols.size))):
            return None
        out = {cid: index[cid].astype(np.int64) for _, cid in first}
        lens = {cid: np.full(m, n, np.int64) for (_, cid), n in zip(first, lengths)}
        return out, lens

    def _messages(self, raw: bytes, index: dict[int, np.ndarray], offset: int):
        """Per channel, the offsets and lengths of the message records of chunk `raw`."""
        buf = np.frombuffer(raw, np.uint8)
        if index:
            fast = self._periodic(buf, index)
            if fast is not None:
                return buf, fast[0], fast[1]
            offs = np.concatenate(list(index.values()))
            order = np.argsort(offs, kind='stable')
            s = offs[order]
            if (len(s) and s[0] == 0 and int(s[-1]) + 31 <= len(buf)
                    and np.all(s[1:] > s[:-1])):
                lens = buf[s[:, None] + np.arange(1, 9)].copy().view('<u8')[:, 0]
                ends = s + 9 + lens
                if (np.all(buf[s] == _MESSAGE) and np.all(lens >= 22)
                        and np.all(ends[:-1] == s[1:]) and int(ends[-1]) == len(buf)):
                    cids = buf[s[:, None] + np.arange(9, 11)].copy().view('<u2')[:, 0]
                    out, out_lens = {}, {}
                    for cid, o in index.items():
                        at = np.searchsorted(s, np.sort(o))
                        if not np.all(cids[at] == cid):
                            break
                        out[cid] = s[at].astype(np.int64)
                        out_lens[cid] = lens[at].astype(np.int64)
                    else:
                        return buf, out, out_lens
        out: dict[int, list[int]] = {}
        out_len: dict[int, list[int]] = {}
        pos = 0
        while pos + 9 <= len(raw):
            op, length = struct.unpack_from('<BQ', raw, pos)
            if pos + 9 + length > len(raw):
                self.damage.append((offset, 'chunk records overrun the chunk (rest dropped)'))
                break
            if op == _MESSAGE and length >= 22:
                (cid,) = struct.unpack_from('<H', raw, pos + 9)
                out.setdefault(cid, []).append(pos)
                out_len.setdefault(cid, []).append(length)
            elif op in (_SCHEMA, _CHANNEL):
                self._record(op, memoryview(raw)[pos + 9:pos + 9 + length], offset)
            pos += 9 + length
        return (buf, {cid: np.array(v, np.int64) for cid, v in out.items()},
                {cid: np.array(v, np.int64) for cid, v in out_len.items()})

    def chunks(self, decode: bool = True):
        """Yield every good `Chunk` in file order (see the module docstring).

        Chunks are decompressed and CRC-checked up to `LOOKAHEAD` chunks ahead in
        a worker thread (zstd and zlib release the GIL) while the caller works on
        the current one; everything else, damage notes included, happens in file
        order as without it. With `decode` False, chunk bodies are skipped unread
        and nothing is yielded: a quick pass for the schemas, channels and
        metadata records.
        """
        try:
            f = self.path.open('rb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot open: {exc.strerror}') from None
        queue: deque = deque()   # ('chunk', future, offset, index) | ('record', op, body, pos)
        worker: list = []        # the thread pool, made at the first chunk
        try:
            with f:
                yield from self._scan(f, decode, queue, worker)
        finally:
            if worker:
                worker[0].shutdown(wait=True, cancel_futures=True)

    LOOKAHEAD = 4
    """Chunks decompressed ahead of the one being yielded (memory: that many chunks)."""

    def _drain(self, queue: deque, keep: int):
        """Act on the queued events, oldest first, until `keep` are left; yield the chunks."""
        while len(queue) > keep:
            item = queue.popleft()
            if item[0] == 'record':
                self._record(*item[1:])
                continue
            if item[0] == 'damage':
                self.damage.append(item[1])
                continue
            _, fut, off, index = item
            raw, lost = fut.result()
            if lost:
                self.damage.append((off, lost))
            else:
                yield Chunk(off, *self._messages(raw, index, off))

    def _scan(self, f, decode: bool, queue: deque, worker: list):
        f.seek(0, 2)
        size = f.tell()
        f.seek(0)
        if f.read(8) != MAGIC:
            raise BagError(f'{self.path}: not an MCAP file (bad magic at byte 0)')
        self._read_summary(f, size)
        resume = sorted(self._chunk_offsets)
        state: dict = {}
        pos, pending = 8, None

        def damage(at: int, what: str) -> None:
            queue.append(('damage', (at, what)))

        while True:
            f.seek(pos)
            head = f.read(9)
            op = length = None
            if len(head) == 9:
                op, length = struct.unpack('<BQ', head)
            if op is not None and op == _MSG_INDEX and pending is not None and \
                    pos + 9 + length <= size and length >= 6:
                body = f.read(length)
                (cid, n) = struct.unpack_from('<HI', body, 0)
                if n % 16 == 0 and 6 + n <= len(body):
                    pairs = np.frombuffer(body, '<u8', n // 8, 6).reshape(-1, 2)
                    pending[3][cid] = pairs[:, 1].astype(np.int64)
                pos += 9 + length
                continue
            if pending is not None:
                queue.append(pending)
                pending = None
                yield from self._drain(queue, self.LOOKAHEAD)
            if op is None:
                if len(head):
                    damage(pos, f'file cut short inside a record header ({size - pos} bytes '
                                'left)')
                break
            if op == 0 or op > _MAX_OP or pos + 9 + length > size:
                nxt = [o for o in resume if o > pos]
                what = ('file ends inside a record (cut short)' if op and op <= _MAX_OP
                        else f'unreadable record (opcode {op:#04x})')
                if nxt:
                    damage(pos, f'{what}; resumed at byte {nxt[0]} from the summary')
                    pos = nxt[0]
                    continue
                damage(pos, f'{what}: the rest of the file ({size - pos} bytes) is lost')
                break
            if op in (_DATA_END, _FOOTER):
                yield from self._drain(queue, 0)
                self.closed = True
                if not self.summary_ok and not any(o >= pos for o, _ in self.damage):
                    self.damage.append((pos, 'no readable summary or footer after the data '
                                             '(other readers fail: `halfcar recover` '
                                             'rewrites the bag)'))
                break
            if op in (_CHUNK, _MSG_INDEX) and not decode:
                pos += 9 + length
                continue
            body = f.read(length)
            if op == _CHUNK:
                if not worker:
                    worker.append(ThreadPoolExecutor(1, thread_name_prefix='mcap-inflate'))
                pending = ('chunk', worker[0].submit(self._inflate, body, pos, state), pos, {})
            else:
                queue.append(('record', op, body, pos))
            pos += 9 + length
        yield from self._drain(queue, 0)
