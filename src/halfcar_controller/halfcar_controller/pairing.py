"""The controller node's two inputs paired by stamp, ROS-free.

The plant publishes ``body/corners`` and ``suspension/deflection`` of a step
with one header stamp; they arrive apart (two subscriptions, any order).  The
controller answers a stamp once it holds both, and once only: a stamp seen
again is counted in `repeated`.  A stamp older than the last answered one
means the plant was restarted (`InputPairing.older`; the node resets its core
and calls `reset`).
"""

from __future__ import annotations

from halfcar_plant.qos import QUEUE_DEPTH

KEEP = QUEUE_DEPTH
"""Unpaired samples kept per input topic: as many as a reader queue holds (the loop takes
every ready ``body/corners`` sample before the ``suspension/deflection`` ones)."""


class InputPairing:
    """Buffers of unpaired ``body/corners`` and ``suspension/deflection`` samples by stamp.

    A sample is any tuple of the fields the node took from its message; `put_corners` and
    `put_deflection` return ``(corners, deflection)`` of a stamp when both are there.
    """

    def __init__(self, keep: int = KEEP):
        self.keep = keep
        self.corners: dict[int, tuple] = {}
        self.deflection: dict[int, tuple] = {}
        self.last_ns = None
        """Stamp [ns] of the last pair returned, None before one (or after `reset`)."""
        self.repeated = 0

    def older(self, ns: int) -> bool:
        """True when stamp `ns` is older than the last pair's: the plant was restarted."""
        return self.last_ns is not None and ns < self.last_ns

    def reset(self) -> None:
        """Forget every sample and the last stamp (the plant started again)."""
        self.corners.clear()
        self.deflection.clear()
        self.last_ns = None

    def put_corners(self, ns: int, sample: tuple):
        """Take the ``body/corners`` sample of `ns`; the pair of `ns` when complete, else None."""
        return self._put(self.corners, ns, sample)

    def put_deflection(self, ns: int, sample: tuple):
        """Take the ``suspension/deflection`` sample of `ns`; the pair of `ns` or None."""
        return self._put(self.deflection, ns, sample)

    def _put(self, buf: dict, ns: int, sample: tuple):
        if (self.last_ns is not None and ns == self.last_ns) or ns in buf:
            self.repeated += 1
            return None
        buf[ns] = sample
        c = self.corners.get(ns)
        d = self.deflection.get(ns)
        if c is None or d is None:
            for side in (self.corners, self.deflection):
                if len(side) > self.keep:
                    del side[min(side)]
            return None
        for side in (self.corners, self.deflection):
            for old in [k for k in side if k <= ns]:
                del side[old]
        self.last_ns = ns
        return c, d


class Standby:
    """What an inactive (standby) controller keeps to take over without a gap, ROS-free.

    While inactive the node pairs its inputs as usual and gives every complete pair to
    `sample` (the newest is kept) and every ``actuator/force`` stamp it sees, any
    controller's, to `answered`.  At activation `take_over` returns the pair to answer
    first: the newest one nobody answered (the plant may be waiting for it), or None.
    """

    def __init__(self):
        self.pair = None
        self.answered_ns = None

    def sample(self, ns: int, corners: tuple, deflection: tuple) -> None:
        """A complete pair of stamp `ns` seen while inactive (the newest is kept)."""
        if self.pair is None or ns > self.pair[0]:
            self.pair = (ns, corners, deflection)

    def answered(self, ns: int) -> None:
        """A force stamped `ns` was published (by another controller, or before deactivating)."""
        if self.answered_ns is None or ns > self.answered_ns:
            self.answered_ns = ns

    def take_over(self):
        """``(ns, corners, deflection)`` to answer first at activation, or None; forgets both."""
        pending, self.pair = self.pair, None
        answered, self.answered_ns = self.answered_ns, None
        if pending is None or (answered is not None and pending[0] <= answered):
            return None
        return pending

    def reset(self) -> None:
        """The plant restarted: nothing kept is valid."""
        self.pair = None
        self.answered_ns = None
