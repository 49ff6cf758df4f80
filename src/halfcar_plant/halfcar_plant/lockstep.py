"""The lockstep protocol of the ROS graph as plain objects driven by events (ROS-free).

`Lockstep` is the plant's side, `RoadAhead` the road's; the nodes only turn
messages into calls and calls into messages (the `Port`), so the protocol is
tested without ROS against the embedded graph (tests/test_protocols.py).

Per step k (t_k = k / rate_hz, stamp ns_k = ``step_ns(k)``), SPEC section 3:

1. ``port.clock(ns_k)`` when k is a multiple of `CLOCK_EVERY`;
2. the road sample stamped ns_k (``road``; samples are buffered by stamp, so the
   road may run ahead and ``ros2 bag play`` may replace it);
3. ``port.outputs(ns_k, outputs, x)`` with ``plant.outputs(z_k)``;
4. the answer stamped ns_k (``command``); ``gate.accept``; integrate t_k ->
   t_k+1 with ``gate.command(t_k)`` and z_k: exactly the embedded graph's order.

The plant never steps without both: a missing one is waited for, with a
warning every `warn_every` seconds of wall time, and after `timeout` seconds
(0: never) the run ends as failed.  Nothing is published twice.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from halfcar_plant.plant import CommandGate, Plant, ns_step, step_ns
from halfcar_plant.stamps import finite_pair, pair_names_ok

ROAD_AHEAD_STEPS = 200
"""Samples the road publishes ahead of the plant's clock (0.2 s at 1 kHz); below QUEUE_DEPTH."""

CLOCK_EVERY = 10
"""The plant publishes ``/clock`` at every CLOCK_EVERY-th step (100 Hz at 1 kHz): enough for
the road to stay ahead and for the nodes' sim time, at a tenth of the wake-ups."""

MAX_BUFFERED = 1_000_000
"""Road samples kept ahead of the plant (a bag played far ahead of the plant)."""


class Port(Protocol):
    """What a protocol sends out; the plant node implements it with publishers."""

    def clock(self, ns: int) -> None: ...

    def outputs(self, ns: int, out, x) -> None: ...

    def log(self, level: str, text: str) -> None: ...


class RoadBuffer:
    """Road samples by stamp: validated, kept ahead of the plant, each used once."""

    def __init__(self):
        self.samples: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.counts = dict(rejected_road=0, late_road=0)

    def put(self, ns: int, position, velocity, names=(), now_ns: int = -1) -> bool:
        """Keep a sample stamped `ns`; False (and counted) if invalid or not after `now_ns`."""
        if not (finite_pair(position) and finite_pair(velocity) and pair_names_ok(names)):
            self.counts['rejected_road'] += 1
            return False
        if ns < now_ns or ns in self.samples or len(self.samples) >= MAX_BUFFERED:
            self.counts['late_road'] += 1
            return False
        self.samples[ns] = (np.array(position, dtype=float), np.array(velocity, dtype=float))
        return True

    def take(self, ns: int):
        """The sample stamped `ns` (removed), or None."""
        return self.samples.pop(ns, None)


class Lockstep:
    """The plant's side of the lockstep protocol.

    Parameters
    ----------
    plant : Plant
    gate : CommandGate
    n_steps : int
        Steps to run; 0 runs until stopped.
    port : Port
    warn_every, timeout : float
        Wall time [s] between waiting warnings, and before a wait fails (0: never).
    """

    WAIT_ROAD, WAIT_COMMAND, DONE = 'road/profile sample', 'actuator/force answer', 'done'

    def __init__(self, plant: Plant, gate: CommandGate, n_steps: int, port: Port,
                 warn_every: float = 1.0, timeout: float = 30.0):
        self.plant, self.gate, self.port = plant, gate, port
        self.rate_hz = int(round(1.0 / plant.dt))
        self.n_steps = int(n_steps)
        self.warn_every, self.timeout = float(warn_every), float(timeout)
        self.road_buffer = RoadBuffer()
        self.counts = dict(late_commands=0, rejected_commands=0, waits=0)
        self.phase = None
        self.ns = 0
        self.z = None
        self.failed = False
        self.reason = ''
        self._since = self._warned = 0.0

    @property
    def done(self) -> bool:
        return self.phase == self.DONE

    def start(self, now: float) -> None:
        """Begin step 0 (the graph is connected)."""
        self._begin(now)

    def road(self, ns: int, position, velocity, names=(), now: float = 0.0) -> None:
        """A ``road/profile`` sample arrived."""
        if self.phase == self.DONE:
            return
        if self.road_buffer.put(ns, position, velocity, names,
                                self.ns if self.phase is not None else -1):
            if self.phase == self.WAIT_ROAD and ns == self.ns:
                self._road_ready(self.road_buffer.take(ns), now)

    def command(self, ns: int, effort, names=(), now: float = 0.0) -> None:
        """An ``actuator/force`` message arrived: the answer to the pending step steps."""
        if self.phase != self.WAIT_COMMAND or ns != self.ns:
            self.counts['late_commands'] += 1
            return
        if pair_names_ok(names):
            self.gate.accept(effort, self.plant.t)   # non-finite: counted in gate.rejected
        else:
            self.counts['rejected_commands'] += 1
        self._step(now)

    def poll(self, now: float) -> None:
        """Wall-clock check while waiting: warn periodically, fail after the timeout."""
        if self.phase not in (self.WAIT_ROAD, self.WAIT_COMMAND):
            return
        waited = now - self._since
        if self.timeout > 0.0 and waited >= self.timeout:
            self.port.log('error', f'no {self.phase} for t = {self.plant.t:.3f} s within '
                          f'lockstep_timeout = {self.timeout:g} s: stopping (failed)')
            self.stop(f'no {self.phase} within {self.timeout:g} s', failed=True)
        elif now - self._warned >= self.warn_every:
            self._warned = now
            self.counts['waits'] += 1
            self.port.log('warn', f'WAITING {waited:.1f} s for the {self.phase} of t = '
                          f'{self.plant.t:.3f} s (the plant does not step without it)')

    def stop(self, reason: str, failed: bool = False) -> None:
        """Stop stepping for good, at a step boundary."""
        if self.phase != self.DONE:
            self.phase = self.DONE
            self.reason = reason
            self.failed = self.failed or failed

    # -- steps ------------------------------------------------------------------------------
    def _begin(self, now: float) -> None:
        self.ns = step_ns(self.plant.k, self.rate_hz)
        self.phase = self.WAIT_ROAD
        self._since = self._warned = now
        if self.plant.k % CLOCK_EVERY == 0:
            self.port.clock(self.ns)
        sample = self.road_buffer.take(self.ns)
        if sample is not None:
            self._road_ready(sample, now)

    def _road_ready(self, sample, now: float) -> None:
        self.z = sample
        self.phase = self.WAIT_COMMAND
        self._since = self._warned = now
        self.port.outputs(self.ns, self.plant.outputs(sample[0]), self.plant.x)

    def _step(self, now: float) -> None:
        if advance(self):
            self._begin(now)


def advance(proto) -> bool:
    """Integrate t_k -> t_k+1 of `proto` (a `Lockstep` or `realtime.Realtime`) with its gate's
    command, saying a watchdog change once; False when the run stopped there (a non-finite
    state, or its duration reached)."""
    plant, gate = proto.plant, proto.gate
    t = plant.t
    u, changed = gate.command(t)
    if changed:
        say_watchdog(proto.port, gate, t)
    plant.step(u, proto.z[0])
    if not np.all(np.isfinite(plant.x)):
        proto.port.log('error', f'the plant state is not finite after t = {t:.6f} s')
        proto.stop('plant state not finite', failed=True)
        return False
    if proto.n_steps and plant.k >= proto.n_steps:
        proto.stop(f'duration reached: {plant.k} steps, t = {plant.t:g} s')
        return False
    return True


def say_watchdog(port: Port, gate: CommandGate, t: float) -> None:
    """Tell once that the watchdog tripped (WARN) or that commands returned (INFO)."""
    if gate.tripped:
        age = t - gate.stamp
        port.log('warn', f'WATCHDOG at t = {t:.3f} s: no valid actuator/force for '
                 + ('ever' if math.isinf(age) else f'{age * 1e3:.0f} ms')
                 + f' (> command_timeout {gate.timeout * 1e3:g} ms of sim time): '
                 'applying u = 0, the passive car, until commands return')
    else:
        port.log('info', f'actuator/force is back at t = {t:.3f} s: control resumed')


class RoadAhead:
    """The road's side: answer the plant's clock t_k with the samples up to t_k+window.

    With `n_steps` (the plant's duration) no sample at or past the plant's end is sent.

    `road` has ``sample(t) -> (z, z_rate)``; t is ``k / rate_hz`` computed as the
    plant computes its time (``k * dt``), so both see the same floats.
    """

    def __init__(self, road, rate_hz: int, window: int = ROAD_AHEAD_STEPS, n_steps: int = 0):
        self.road = road
        self.n_steps = int(n_steps)
        self.rate_hz = int(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.window = int(window)
        self.next_k = 0
        self.last_k = -1
        self.off_grid = 0
        self.bad_samples = 0

    def clock(self, ns: int) -> list[tuple[int, tuple, tuple]]:
        """Samples ``(ns_j, z, z_rate)`` to publish now that the plant is at `ns`.

        A clock behind the last one (a restarted plant) starts again from it; a
        clock off the rate_hz grid is counted in `off_grid` and answered with nothing.
        """
        k = ns_step(ns, self.rate_hz)
        if step_ns(k, self.rate_hz) != ns:
            self.off_grid += 1
            return []
        if k < self.last_k:
            self.next_k = k
        self.last_k = k
        out = []
        last = k + self.window
        if self.n_steps:
            last = min(last, self.n_steps - 1)
        while self.next_k <= last:
            j = self.next_k
            self.next_k += 1
            z, z_rate = self.road.sample(j * self.dt)
            values = (float(z[0]), float(z[1])), (float(z_rate[0]), float(z_rate[1]))
            if all(math.isfinite(v) for pair in values for v in pair):
                out.append((step_ns(j, self.rate_hz), *values))
            else:
                self.bad_samples += 1
        return out
