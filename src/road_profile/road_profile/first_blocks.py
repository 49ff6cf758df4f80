"""The grid a fresh road generated for its first block, kept for the next road just like it.

A study drives many vehicles over few roads: issue 9's sweep runs 1,200 vehicles over 100
random roads (50 seeds x 2 speeds), each road twelve times, and a tuning study drives every
trial over the same cases.  Generating a random road is ~0.4 ms per 10 s run, as long as
the rest of a run's set-up and metrics together.  So the state a road is in after its first
`sample_block` since it was made (or `reset`) is kept here (the grid points it holds, its
indices, its generator's state: the random draws and the recursion, not the samples, which
one kernel pass makes again), by everything that state depends on; the next road with the
same key takes a copy and goes on from there exactly as if it had generated it (the same
samples, later blocks, memory and errors).

Bounded in bytes (`MAX_BYTES`), least recently used out first, shared by the threads of a
process (a lock around the table; two threads may both generate a missing block, and
either copy is the same).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Hashable

import numpy as np

__all__ = ['FirstBlocks', 'FIRST_BLOCKS', 'MAX_BYTES']

MAX_BYTES = 32 << 20
"""What the process keeps at most: 32 MiB (the sweep's 100 roads of 10 s: 7.8 MiB)."""


class FirstBlocks:
    """A table ``key -> state`` (a tuple), least recently used out first, at most
    `max_bytes` of the arrays in the states."""

    def __init__(self, max_bytes: int = MAX_BYTES):
        self.max_bytes = int(max_bytes)
        self._table: OrderedDict = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    @staticmethod
    def _size(state: tuple) -> int:
        return sum(a.nbytes for a in state if isinstance(a, np.ndarray))

    def get(self, key: Hashable) -> tuple | None:
        """The state kept for `key` (the caller copies what it changes), or None."""
        with self._lock:
            item = self._table.get(key)
            if item is None:
                self.misses += 1
                return None
            self._table.move_to_end(key)
            self.hits += 1
            return item

    def put(self, key: Hashable, state: tuple[Any, ...]) -> None:
        """Keep `state` (not copied: the caller hands over arrays of its own)."""
        size = self._size(state)
        if size > self.max_bytes:
            return
        with self._lock:
            old = self._table.pop(key, None)
            if old is not None:
                self._bytes -= self._size(old)
            self._table[key] = state
            self._bytes += size
            while self._bytes > self.max_bytes:
                _, dropped = self._table.popitem(last=False)
                self._bytes -= self._size(dropped)

    def clear(self) -> None:
        with self._lock:
            self._table.clear()
            self._bytes = 0

    def __len__(self) -> int:
        return len(self._table)

    @property
    def nbytes(self) -> int:
        """Bytes of arrays held."""
        return self._bytes


FIRST_BLOCKS = FirstBlocks()
"""The process's table (`iso8608.RandomRoad.sample_block`)."""
