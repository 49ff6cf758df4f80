"""The realtime scheduler of the plant (ROS-free): the plant's /clock paced by the steady clock.

One time base for the graph: the plant's step grid.  Tick k is due at wall time
``t0 + k / rate_hz`` (steady clock).  At tick k >= 1 the plant integrates
t_k-1 -> t_k with the gate's command (the answer to the outputs of t_k-1, if it
came in time) and the road sample of t_k-1, then sends ``/clock`` = t_k (every
`CLOCK_EVERY` ticks) and the outputs of t_k on the road sample stamped t_k, which
the road (`RoadAhead`) published up to ``ROAD_AHEAD_STEPS`` ticks earlier.  Road, plant and command
stamps are therefore equal, and with every answer in time the trajectory is
the lockstep one.

The command gate starts armed at t = 0 with u = 0, so the watchdog stays quiet
while the first answer travels; counted per run: late ticks (started more than
`late_after` after their due time), stale commands (the answer to t_k-1 had not
arrived at tick k; `stale_after_start` counts those after the first
command_timeout) and missing road samples (the previous one is held).
"""

from __future__ import annotations

from .lockstep import CLOCK_EVERY, Port, RoadBuffer, advance
from .plant import CommandGate, Plant, ns_step, step_ns
from .stamps import pair_names_ok


class Realtime:
    """Plant stepping on a steady-clock schedule; driven by `road`, `command` and `tick`."""

    def __init__(self, plant: Plant, gate: CommandGate, n_steps: int, port: Port,
                 late_after: float | None = None):
        self.plant, self.gate, self.port = plant, gate, port
        self.rate_hz = int(round(1.0 / plant.dt))
        self.dt = plant.dt
        self.n_steps = int(n_steps)
        self.late_after = 0.5 * self.dt if late_after is None else float(late_after)
        self.road_buffer = RoadBuffer()
        self.counts = dict(late_ticks=0, stale_commands=0, stale_after_start=0,
                           missing_road=0, late_commands=0, rejected_commands=0)
        self.lateness: list[float] = []
        """Start of each tick after its due time [s] (for benchmarks)."""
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

    def tick(self, now: float) -> None:
        """Tick k+1 (call at or after `next_due`): integrate, then publish t_k+1."""
        if self.done:
            return
        late = now - self.next_due()
        self.lateness.append(late)
        if late > self.late_after:
            self.counts['late_ticks'] += 1
        t = self.plant.t
        if self.command_k != self.plant.k:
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
