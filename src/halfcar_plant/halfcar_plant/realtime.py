"""The realtime scheduler of the plant (ROS-free): the plant's /clock paced by the steady clock.

One time base for the graph: the plant's step grid.  Tick k is due at wall time
``t0 + k / rate_hz`` (steady clock).  At tick k >= 1 the plant integrates
t_k-1 -> t_k with the gate's command (the answer to the outputs of t_k-1, if it
came in time) and the road sample of t_k-1, then sends ``/clock`` = t_k (every
`CLOCK_EVERY` ticks) and the outputs of t_k on the road sample stamped t_k, which
the road (`RoadAhead`) published up to ``ROAD_AHEAD_STEPS`` ticks earlier.  Road, plant and command
stamps are therefore equal.

A tick waits for its answer (`poll`): when tick k is due and the answer to
t_k-1 has not come, the plant holds the tick until it comes, for at most
`hold` seconds of wall time past the due time (plant_node's ``realtime_hold``);
only then does it step with the held command (a stale command; the watchdog
trips after command_timeout of sim time of them).  While the watchdog is
tripped (no controller) ticks do not wait.  A held tick is a late tick, and the
ticks after it catch up on the schedule, each still with its answer.  So every
answer that comes within `hold` of its due time is used, and the trajectory is
then the lockstep one whatever the delays.  ``hold = 0`` keeps the schedule
strictly: an answer not there at the due time is stale, as on an ECU.

The command gate starts armed at t = 0 with u = 0, so the watchdog stays quiet
while the first answer travels; counted per run: late ticks (started more than
`late_after` after their due time), stale commands (the answer to t_k-1 had not
arrived at tick k; `stale_after_start` counts those after the first
command_timeout), held ticks (late ticks that waited for their answer; the
others started late because the plant itself ran late) and missing road samples
(the previous one is held).
"""

from __future__ import annotations

import numpy as np

from halfcar_plant.lockstep import CLOCK_EVERY, Port, RoadBuffer, advance
from halfcar_plant.plant import CommandGate, Plant, ns_step, step_ns
from halfcar_plant.stamps import pair_names_ok


class Realtime:
    """Plant stepping on a steady-clock schedule; driven by `road`, `command` and `tick`."""

    def __init__(self, plant: Plant, gate: CommandGate, n_steps: int, port: Port,
                 late_after: float | None = None, hold: float = 0.1):
        self.plant, self.gate, self.port = plant, gate, port
        self.hold = float(hold)
        self.rate_hz = int(round(1.0 / plant.dt))
        self.dt = plant.dt
        self.n_steps = int(n_steps)
        self.late_after = 0.5 * self.dt if late_after is None else float(late_after)
        self.road_buffer = RoadBuffer()
        self.counts = dict(late_ticks=0, held_ticks=0, stale_commands=0, stale_after_start=0,
                           missing_road=0, late_commands=0, rejected_commands=0)
        self.lateness = LatenessHistogram()
        """Start of each tick after its due time (memory bounded: a run may be endless)."""
        self._held = False
        self.t0 = None
        self.z = None
        self.command_k = -1
        self.done = False
        self.failed = False
        self.reason = ''

    def started(self) -> bool:
        return self.t0 is not None

    def prime(self) -> None:
        """Ask for the road ahead of step 0 (``/clock`` = 0) before the schedule starts."""
        self.port.clock(step_ns(0, self.rate_hz))

    def ready(self) -> bool:
        """True when the road sample of t_0 is there: the schedule may start."""
        return step_ns(0, self.rate_hz) in self.road_buffer.samples

    def start(self, now: float) -> None:
        """Tick 0 at wall time `now`: publish the outputs of t_0."""
        self.t0 = now
        self.gate.accept([0.0, 0.0], 0.0)
        self.z = self.road_buffer.take(step_ns(0, self.rate_hz))
        self.port.outputs(step_ns(0, self.rate_hz), self.plant.outputs(self.z[0]), self.plant.x)

    def next_due(self) -> float:
        """Wall time [s] the next tick is due."""
        return self.t0 + (self.plant.k + 1) * self.dt

    def road(self, ns: int, position, velocity, names=(), now: float = 0.0) -> None:
        """A ``road/profile`` sample arrived (kept until its tick)."""
        self.road_buffer.put(ns, position, velocity, names,
                             step_ns(self.plant.k, self.rate_hz) if self.started() else -1)

    def command(self, ns: int, effort, names=(), now: float = 0.0) -> None:
        """An ``actuator/force`` message: taken if it answers the outputs of the current t_k."""
        k = ns_step(ns, self.rate_hz)
        if k != self.plant.k or k == self.command_k:
            self.counts['late_commands'] += 1
        elif not pair_names_ok(names):
            self.counts['rejected_commands'] += 1
        elif self.gate.accept(effort, self.plant.t):
            self.command_k = k

    def answered(self) -> bool:
        """True when the answer to the outputs of the current t_k has been taken."""
        return self.command_k == self.plant.k

    def poll(self, now: float) -> float:
        """Tick if it is due and answered (or held too long); return when to poll again.

        A due tick whose answer is missing is held up to `hold` past its due
        time, unless the watchdog is tripped.  Returns the wall time [s]
        of the next due tick or the end of the hold (an arriving answer ends a
        hold earlier: poll again then).
        """
        if self.done:
            return now
        due = self.next_due()
        if now < due:
            return due
        if not self.answered() and not self.gate.tripped and now < due + self.hold:
            self._held = True
            return due + self.hold
        self.tick(now)
        return now if self.done else self.next_due()

    def tick(self, now: float) -> None:
        """Tick k+1 now, answered or not (`poll` decides when): integrate, publish t_k+1."""
        if self.done:
            return
        late = now - self.next_due()
        self.lateness.add(late)
        if late > self.late_after:
            self.counts['late_ticks'] += 1
            if self._held:
                self.counts['held_ticks'] += 1
        self._held = False
        t = self.plant.t
        if not self.answered():
            self.counts['stale_commands'] += 1
            if t >= self.gate.timeout:
                self.counts['stale_after_start'] += 1
        if not advance(self):
            return
        ns = step_ns(self.plant.k, self.rate_hz)
        if self.plant.k % CLOCK_EVERY == 0:
            self.port.clock(ns)
        sample = self.road_buffer.take(ns)
        if sample is None:
            self.counts['missing_road'] += 1
        else:
            self.z = sample
        self.port.outputs(ns, self.plant.outputs(self.z[0]), self.plant.x)

    def stop(self, reason: str, failed: bool = False) -> None:
        """Stop for good (at a tick boundary)."""
        if not self.done:
            self.done, self.reason = True, reason
            self.failed = self.failed or failed


class LatenessHistogram:
    """How late ticks started [s]: a histogram of `BIN` bins up to `TOP`, bounded memory.

    Quantiles are the upper edge of their bin (at most `BIN` high); the maximum is exact.
    """

    BIN = 5e-6
    TOP = 0.2

    def __init__(self):
        self.bins = np.zeros(int(round(self.TOP / self.BIN)) + 1, np.int64)
        self.n = 0
        self.max = -np.inf

    def add(self, late: float) -> None:
        self.bins[min(max(int(late / self.BIN), 0), self.bins.size - 1)] += 1
        self.n += 1
        self.max = max(self.max, late)

    def quantile(self, q: float) -> float:
        """The `q` quantile [s] (upper bin edge; the last bin holds everything over TOP)."""
        if self.n == 0:
            return float('nan')
        i = int(np.searchsorted(np.cumsum(self.bins), q * self.n))
        return min((i + 1) * self.BIN, self.max) if i < self.bins.size - 1 else self.max

    def over(self, seconds: float) -> int:
        """Ticks that started more than `seconds` late (to the bin: multiples of BIN)."""
        return int(self.bins[int(round(seconds / self.BIN)):].sum())

    def __len__(self) -> int:
        return self.n
