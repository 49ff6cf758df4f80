"""When plant_node takes step 0: its start gate, ROS-free.

A reliable writer delivers only to the readers matched when it publishes: a
message sent before then is lost, and in lockstep nothing is re-sent.  So the
plant steps only once every reader it needs is there (the node says which ones
are missing: road source, controller, recorder) and has stayed so for
`START_SETTLE` s of wall time.  Realtime then primes its protocol first (the
road ahead of t_0 is asked for) and starts when the protocol is ready.
"""

from __future__ import annotations

from typing import Callable

START_SETTLE = 0.5
"""Wall time [s] the start conditions must hold before step 0."""

CHECK_PERIOD = 0.01
"""Wall time [s] between two looks at the graph (each costs a few graph queries)."""

PRIMED_PERIOD = 0.001
"""Wall time [s] between two looks at a primed protocol (its road samples are coming)."""


class StartGate:
    """Start `protocol` (`Lockstep` or `Realtime`) once nothing is `missing` any more.

    Parameters
    ----------
    protocol : Lockstep or Realtime
        Gets ``start(now)``; with `prime`, ``prime()`` first and ``ready()`` until true.
    missing : callable
        ``missing()`` lists what the graph still lacks (empty: every reader is there).
    prime : bool
        Realtime: prime the protocol, then start it when it is ready.
    settle : float
        `START_SETTLE` by default.
    """

    def __init__(self, protocol, missing: Callable[[], list], prime: bool,
                 settle: float = START_SETTLE):
        self.protocol = protocol
        self.missing = missing
        self.prime = prime
        self.settle = settle
        self.started = False
        self.started_at = None
        """Wall time [s] of step 0's start, None before."""
        self.primed = False
        self._ready_since = None
        self._checked_at = -1.0

    def poll(self, now: float) -> float:
        """Look at the graph (or the primed protocol) at wall time `now` [s]; seconds to sleep."""
        if self.started:
            return 0.0
        if self.primed:
            if self.protocol.ready():
                self._begin(now)
            return PRIMED_PERIOD
        if now - self._checked_at < CHECK_PERIOD:
            return CHECK_PERIOD
        self._checked_at = now
        if self.missing():
            self._ready_since = None
        elif self._ready_since is None:
            self._ready_since = now
        elif now - self._ready_since >= self.settle:
            if self.prime:
                self.primed = True
                self.protocol.prime()
            else:
                self._begin(now)
        return CHECK_PERIOD

    def _begin(self, now: float) -> None:
        self.started = True
        self.started_at = now
        self.protocol.start(now)
