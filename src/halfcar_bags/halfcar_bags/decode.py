"""Decoding and aligning the SPEC topics of bag chunks (the inner part of `reader`).

`decode` turns the message records of one topic in one chunk into stamps and
values: with `TopicLayout` views when the payloads have this project's fixed
layout, else message by message through rosbags. `Aligner` joins the seven
topics on header.stamp across chunks and emits the stamps all have reached.
"""

from __future__ import annotations

import numpy as np

from halfcar_bags.messages import JS_FIELDS, SOURCES, TOPICS, BagError, layout, n_values, typestore
from halfcar_bags.scan import McapScan
from halfcar_plant.rundata import RunData

__all__ = ['decode', 'run_data', 'Aligner']


def _ordered(msg, names, field) -> np.ndarray:
    arr = np.asarray(getattr(msg, field), dtype=float)
    got = list(msg.name)
    if got[:len(names)] == list(names) and len(arr) >= len(names):
        return arr[:len(names)]
    out = np.full(len(names), np.nan)
    for i, n in enumerate(names):
        if n in got and got.index(n) < len(arr):
            out[i] = arr[got.index(n)]
    return out


def _extract(rel: str, msg) -> np.ndarray:
    if rel == 'body/accel':
        return np.array([msg.accel.linear.z, msg.accel.angular.y])
    names, filled = JS_FIELDS[rel]
    return np.concatenate([_ordered(msg, names, f) for f in filled])


def decode(rel: str, buf: np.ndarray, rec: np.ndarray, lens: np.ndarray, scan: McapScan,
            chunk_offset: int):
    """(stamps [ns], values) of the message records at `rec` (length fields `lens`)."""
    lens = lens - 22
    starts = rec + 31
    lay = layout(rel)
    if len(rec) and np.all(lens == lay.size):
        fast = lay.decode(buf, starts)
        if fast is not None:
            return fast
    ts, msgtype = typestore(), TOPICS[rel]
    stamps, rows = [], []
    for s, n in zip(starts.tolist(), lens.tolist()):
        try:
            msg = ts.deserialize_cdr(buf[s:s + n].tobytes(), msgtype)
            row = _extract(rel, msg)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        except Exception:  # noqa: BLE001 - a payload rosbags cannot decode is damage
            scan.damage.append((chunk_offset, f'undecodable {rel} message dropped'))
            continue
        stamps.append(stamp)
        rows.append(row)
    return (np.array(stamps, dtype=np.int64),
            np.array(rows, dtype=float).reshape(len(rows), n_values(rel)))


def run_data(stamps: np.ndarray, cols: dict[str, np.ndarray]) -> RunData:
    rp, acc, co = cols['road/profile'], cols['body/accel'], cols['body/corners']
    de, ty, st = cols['suspension/deflection'], cols['tyre/load'], cols['state']
    return RunData(
        t=stamps.astype(float) / 1e9, road=rp[:, 0:2], road_rate=rp[:, 2:4],
        heave_acc=acc[:, 0], pitch_acc=acc[:, 1], corner_pos=co[:, 0:2],
        corner_vel=co[:, 2:4], corner_acc=co[:, 4:6], deflection=de[:, 0:2],
        deflection_rate=de[:, 2:4], tyre_deflection=ty[:, 0:2], tyre_load=ty[:, 2:4],
        position=st[:, 0:4], velocity=st[:, 4:8], force=cols['actuator/force'][:, 0:2])


class Aligner:
    """Per-topic stamps waiting for the other topics; emits the stamps all have reached."""

    def __init__(self, where: str):
        self.where = where
        self.pending = {rel: (np.zeros(0, np.int64), np.zeros((0, n_values(rel))))
                        for rel in TOPICS}
        self.last = {rel: None for rel in TOPICS}
        self.first = {rel: None for rel in TOPICS}
        self.count = {rel: 0 for rel in TOPICS}
        self.dropped = self.duplicates = self.emitted = 0

    def _in_order(self, s0: np.ndarray) -> bool:
        """True when stamps `s0` can be emitted as they are (nothing waiting, all new)."""
        if any(len(s) for s, _ in self.pending.values()) or not len(s0):
            return False
        prev = [x for x in self.last.values() if x is not None]
        if not (np.all(s0[1:] > s0[:-1]) and (not prev or s0[0] > max(prev))):
            return False
        for rel in TOPICS:
            if self.first[rel] is None:
                self.first[rel] = int(s0[0])
            self.count[rel] += len(s0)
            self.last[rel] = int(s0[-1])
        self.emitted += len(s0)
        return True

    def add_steps(self, stamps: np.ndarray, block: RunData) -> RunData | None:
        """Take a chunk of whole steps (every topic at every stamp)."""
        if self._in_order(stamps):
            return block
        return self.add_chunk({rel: (stamps, np.column_stack([getattr(block, f) for f in src]))
                               for rel, src in SOURCES.items()})

    def add_chunk(self, decoded: dict) -> RunData | None:
        """Take one chunk's decoded topics; when all share stamps, as ours do, emit at once."""
        if len(decoded) == len(TOPICS):
            s0 = decoded['road/profile'][0]
            if (all(np.array_equal(s, s0) for s, _ in decoded.values())
                    and self._in_order(s0)):
                return run_data(s0, {rel: v for rel, (_, v) in decoded.items()})
        for rel, (stamps, values) in decoded.items():
            self.add(rel, stamps, values)
        return self.take()

    def add(self, rel: str, stamps: np.ndarray, values: np.ndarray) -> None:
        if not len(stamps):
            return
        prev = self.last[rel]
        back = np.flatnonzero(np.diff(stamps) < 0)
        if len(back) or (prev is not None and stamps[0] < prev):
            at = int(stamps[back[0] + 1]) if len(back) else int(stamps[0])
            raise BagError(f'{self.where}: stamps of {rel} go backwards (to {at / 1e9:.9f} s '
                           f'after {(int(stamps[back[0]]) if len(back) else prev) / 1e9:.9f} s)')
        if self.first[rel] is None:
            self.first[rel] = int(stamps[0])
        self.count[rel] += len(stamps)
        self.last[rel] = int(stamps[-1])
        s, v = self.pending[rel]
        s, v = np.concatenate((s, stamps)), np.concatenate((v, values))
        keep = np.append(s[1:] != s[:-1], True)  # of equal stamps the last wins
        self.duplicates += int(len(s) - keep.sum())
        self.pending[rel] = (s[keep], v[keep])

    def take(self, final: bool = False) -> RunData | None:
        seen = [x for x in self.last.values() if x is not None]
        if not seen or (not final and len(seen) < len(TOPICS)):
            return None
        horizon = max(seen) if final else min(seen)
        done = {rel: s <= horizon for rel, (s, _) in self.pending.items()}
        union = np.unique(np.concatenate([s[done[rel]] for rel, (s, _) in self.pending.items()]))
        common = union
        for rel, (s, _) in self.pending.items():
            common = np.intersect1d(common, s[done[rel]], assume_unique=True)
        cols = {}
        for rel, (s, v) in self.pending.items():
            cols[rel] = v[np.searchsorted(s, common)]
            self.pending[rel] = (s[~done[rel]], v[~done[rel]])
        self.dropped += len(union) - len(common)
        self.emitted += len(common)
        return run_data(common, cols) if len(common) else None

    def check_final(self) -> None:
        for rel in TOPICS:
            if self.count[rel] > 1 and self.first[rel] == self.last[rel]:
                raise BagError(f'{self.where}: all {self.count[rel]} {rel} messages carry the '
                               f'same stamp ({self.first[rel] / 1e9:.9f} s): not a time series')
