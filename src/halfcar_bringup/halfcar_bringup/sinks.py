"""Several sinks of the embedded graph behind one (bag, live view, progress)."""

from __future__ import annotations


class Tee:
    """Hands every step or block to each of `sinks`, in order.

    Offers both sink interfaces of `run_graph`: ``write_block(block)`` and the
    per-step ``record(t, road, road_rate, out, x, u)``.
    """

    def __init__(self, *sinks):
        self.sinks = tuple(s for s in sinks if s is not None)

    def record(self, *args) -> None:
        for s in self.sinks:
            s.record(*args)

    def write_block(self, block) -> None:
        for s in self.sinks:
            s.write_block(block)
