"""Record the embedded graph to a rosbag2 MCAP bag, in blocks of steps (SPEC section 6).

A bag is a rosbag2 directory ``NAME/metadata.yaml`` + ``NAME/NAME_0.mcap``:
profile ``ros2``, ``ros2msg`` schemas with the full definitions, ``cdr``
payloads byte-identical to rosbags' ``serialize_cdr``, zstd chunks with
CRCs, message and chunk indexes, a summary, the ``rosbag2`` metadata record,
QoS and ``topic_type_hash`` in the channel metadata, log time = publish time
= header stamp. The MCAP structure is written by `mcap.writer.Writer`
(`bagfile.BagFile`); the messages of a block of steps are serialised by numpy
straight into the chunk buffer, from the record rows of the compiled loop
(`StepLayout.write`: one template copy per step, then one strided assignment
per run of contiguous fields), with no Python per message. Where the bag
goes and when it replaces an old one is `target.BagTarget`'s business.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from halfcar_bags.target import BagTarget, BagWriteError
from halfcar_bags.bagfile import BagFile
from halfcar_bags.messages import QOS_TEXT, TOPICS, StepLayout
from halfcar_plant.field_table import FIELDS_KEY, fields_json
from halfcar_plant.rundata import RECORD_WIDTH, RunData, record_rows

__all__ = ['BagRecorder']

_ROW = RECORD_WIDTH  # t + the 30 values of one step, in `record`'s order


class BagRecorder:
    """Record steps of the embedded graph to a rosbag2 MCAP bag (a sink of `run_graph`).

    Use it as a context manager. On a normal exit, and on KeyboardInterrupt
    or SystemExit, the bag is finalised (summary, footer, metadata.yaml) in
    its temporary directory and renamed into place; on any other exception
    the temporary directory is removed and an existing bag stays untouched.

    Parameters
    ----------
    path : str or Path
        Bag directory ``NAME``; the MCAP file inside is ``NAME_0.mcap``.
    namespace : str
        Prefix of the topic names, ``/halfcar`` by default; ``/`` for none.
    custom_data : dict of str to str, optional
        Stored in metadata.yaml ``custom_data`` and, at the start of the file,
        in an MCAP metadata record ``halfcar`` (so that a killed run keeps it),
        with the field table (`field_table.FIELDS_KEY`: what each array of each
        topic holds, its meaning and unit) added, replacing one given.
    force : bool
        Replace an existing bag at `path` (refused with a `BagError` otherwise).
    compress : bool
        zstd chunk compression.
    chunk_size : int
        Uncompressed chunk size [bytes] (768 KiB, about 0.85 s of simulation);
        a hard kill loses the chunk being filled and the one being compressed.
    """

    def __init__(self, path, namespace: str = '/halfcar',
                 custom_data: dict[str, str] | None = None, force: bool = False, *,
                 compress: bool = True, chunk_size: int = 768 * 1024):
        self.path = Path(path)
        ns = '/' + namespace.strip('/')
        self.namespace = ns
        self.topics = {rel: (ns.rstrip('/') + '/' + rel) for rel in TOPICS}
        self.custom_data = {**{str(k): v if isinstance(v, str) else json.dumps(v)
                               for k, v in (custom_data or {}).items()},
                            FIELDS_KEY: fields_json()}   # this writer's table, always
        self.force = force
        self._compress = compress
        self._chunk_size = int(chunk_size)
        self._bag: BagFile | None = None
        self._target: BagTarget | None = None
        self.steps = 0

    # -- lifecycle
    def open(self) -> 'BagRecorder':
        """Lock the target, create the temporary bag and register the seven topics."""
        self._target = BagTarget(self.path, self.force)
        tmp = self._target.acquire()
        try:
            bag = BagFile(tmp, self.path.name, self._chunk_size, self._compress)
            ids = {rel: bag.add_topic(self.topics[rel], TOPICS[rel], qos_text=QOS_TEXT)
                   for rel in TOPICS}
            bag.add_metadata('halfcar', self.custom_data)
        except OSError as exc:
            self._target.discard()
            raise BagWriteError(f'{self.path}: cannot write the bag: '
                                f'{exc.strerror or exc}') from None
        except BaseException:
            self._target.discard()
            raise
        self._bag = bag
        self._layout = StepLayout(ids)
        self._per_chunk = self._chunk_size // self._layout.size + 1
        self._rows = np.empty((self._per_chunk, _ROW))
        self._n = 0
        return self

    def close(self) -> None:
        """Finalise the bag and move it into place (idempotent)."""
        if self._bag is None:
            return
        bag, self._bag = self._bag, None
        try:
            self._flush_rows(bag)
            bag.close(self.custom_data)
        except OSError as exc:
            bag.abort()
            self._target.discard()
            raise BagWriteError(f'{self.path}: cannot write the bag: '
                                f'{exc.strerror or exc}') from None
        except BaseException:
            bag.abort()
            self._target.discard()
            raise
        self._target.commit()

    def abort(self) -> None:
        """Drop the bag being written; an existing bag at `path` stays as it was."""
        if self._bag is not None:
            self._bag.abort()
            self._bag = None
            self._target.discard()

    def __enter__(self) -> 'BagRecorder':
        """Open the bag."""
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> bool:
        """Finalise (normal exit, Ctrl-C, exit) or discard (failure); never swallow."""
        if exc_type is None or issubclass(exc_type, (KeyboardInterrupt, SystemExit)):
            self.close()
        else:
            self.abort()
        return False

    # -- the hot paths
    def write_block(self, block: RunData) -> None:
        """Write B >= 1 consecutive steps (the sink interface of the run loop)."""
        bag = self._require_open()
        if self._n:
            self._flush_rows(bag)
        self._write(bag, record_rows(block))

    def record(self, t: float, road, road_rate, out, x, u) -> None:
        """Buffer one step (arguments as `rundata.RunBuffer.record`); written a chunk at a time."""
        if self._bag is None:
            self._require_open()
        try:
            np.concatenate(((t,), road, road_rate, (out.heave_acc, out.pitch_acc),
                            out.corner_pos, out.corner_vel, out.corner_acc, out.deflection,
                            out.deflection_rate, out.tyre_deflection, out.tyre_load, x, u),
                           out=self._rows[self._n])
        except (TypeError, ValueError):
            raise ValueError('BagRecorder records one vehicle: road, road_rate, the pairs of '
                             '`out` and u must have shape (2,), x shape (8,)') from None
        self._n += 1
        if self._n == self._per_chunk:
            self._flush_rows(self._bag)

    # -- internals
    def _require_open(self) -> BagFile:
        if self._bag is None:
            raise RuntimeError('BagRecorder is not open (use it as a context manager)')
        return self._bag

    def _flush_rows(self, bag: BagFile) -> None:
        if self._n:
            rows = self._rows[:self._n]
            self._n = 0
            self._write(bag, rows)

    def _write(self, bag: BagFile, rows: np.ndarray) -> None:
        try:
            self._write_steps(bag, rows)
        except OSError as exc:  # a full disk, a vanished directory: one line, not a traceback
            raise BagWriteError(f'{self.path}: cannot write the bag: '
                                f'{exc.strerror or exc}') from None

    def _write_steps(self, bag: BagFile, rows: np.ndarray) -> None:
        lay = self._layout
        b = len(rows)
        i = 0
        while i < b:
            room = max(1, (self._chunk_size - bag.pending) // lay.size + 1)
            j = min(b, i + room)
            out = bag.reserve((j - i) * lay.size)
            ns = lay.write(out, rows[i:j])
            steps = np.arange(j - i, dtype=np.uint64) * np.uint64(lay.size)
            t = ns.astype(np.uint64)
            index = {cid: (t, steps + np.uint64(off)) for cid, off in lay.record_offsets}
            bag.add_reserved(len(out), index, int(ns.min()), int(ns.max()))
            i = j
        self.steps += b
