"""The embedded graph: road, plant and controller cores wired in one process, for one vehicle
or a batch of them.

The causality is that of SPEC section 3, identical to the ROS graph in
lockstep mode: at step k the road gives its sample at t_k, the plant its
outputs at t_k, the controller answers with u_k, and the plant integrates
t_k -> t_k+1 with u_k and the road sample at t_k held.

Runs go in blocks of steps.  A batch (`run_graphs`: lanes, one per vehicle)
keeps every vehicle's state, controller state and command gate as one row of
an array; per block the roads give their samples (open loop), then one
compiled call (`loop.run_block`) does outputs -> controller -> command gate -> RK4
for every step of every vehicle of a slice of the batch (`vector_block`: the
plant across vehicles, the controllers and gates per vehicle between; the
same arithmetic for each vehicle as for a run alone, so each vehicle's bits
are its single run's), and each vehicle's block goes to its own sinks as a
`RunData` of views (a vehicle whose one sink is its metrics has them taken inside the
call instead, `run_block`'s `win`).  A single run (`run_graph`) is the batch of one.  Lanes
whose road, plant or controller have no kernels (a test double, a batched
plant, a controller without a compiled law) run one at a time in Python
(`stepwise.python_block`).  Choices and figures: docs/kernels.md ("The
batched loop").
"""

from __future__ import annotations

import functools
import inspect
import threading
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from halfcar_plant.plant import CommandGate, Plant
from halfcar_plant.rundata import RECORD_WIDTH, RunData

from halfcar_bringup.metrics.window_pass import stacked, unstack
from halfcar_bringup.run.loop import (VECTOR_WORK, controller_step,  # noqa: F401 - the
                                      run_block, vector_block)   # names the tests know
from halfcar_bringup.run.stepwise import (GraphStats, as_sinks, measurement,  # noqa: F401
                                          nonfinite_line, python_block)

BLOCK_STEPS = 1000
"""Steps per block handed to the sinks (1 s of simulated time at 1 kHz)."""

CALL_VEHICLE_STEPS = 1 << 17
"""Vehicle-steps of one compiled call at most (vehicles x block steps; at least one vehicle):
bounds the record rows in memory (32 MiB) whatever the batch size, and the time before a
stop is seen (a few ms to ~0.2 s)."""

CALL_VEHICLES = 8
"""Vehicles of one compiled call at most: one AVX-512 register of doubles (two of AVX2).  A
call of more is not faster: each vehicle's record rows are one more store stream a step
(measured, passive: 32-64 vehicles 1.3-1.8x the ns a vehicle-step of 8-16, and 13 vehicles,
8 in the register and 5 in the scalar remainder, 1.5-2x those of 8)."""

FUSED_ROWS = 128
"""Record rows per vehicle of a call whose metrics are taken inside the loop (`run_block`'s
`win`): 8 vehicles x 128 rows x 248 bytes, 254 KiB, stay in L2 between the steps that write
them and the pass that reads them."""


def call_vehicles(block_steps: int) -> int:
    """Vehicles of one compiled call of `block_steps` steps."""
    return max(1, min(CALL_VEHICLES, CALL_VEHICLE_STEPS // block_steps))


_python_block = python_block   # the name the tests know

_scratch = threading.local()


def call_buffers(G: int, n: int, reuse: bool, rows: int | None = None):
    """The road rows (G, n, 4), record rows (G, `rows` or n, RECORD_WIDTH) and zeroed events
    (G, n) of one compiled call.

    With `reuse` (every sink of the call keeps no view of a block, `keeps_no_blocks`), they
    are this thread's, the same memory from call to call and batch to batch (each as large
    as the largest call has needed, 36 MiB at most, kept while the thread lives; a study's
    calls with their metrics inside the loop need 128 record rows a vehicle, `FUSED_ROWS`):
    a study's calls then touch no new pages (a new 20 MiB record each call cost the sweep
    ~0.4 s of system time in page faults, 2026-12-21).
    Without it, new arrays: the sinks' blocks are views of them.
    """
    r = n if rows is None else rows
    if not reuse:
        return (np.empty((G, n, 4)), np.empty((G, r, RECORD_WIDTH)),
                np.zeros((G, n), dtype=np.int64))
    size = G * n
    need = (size * 4, G * r * RECORD_WIDTH, size)
    bufs = getattr(_scratch, 'bufs', None) or (np.empty(0), np.empty(0), np.empty(0, np.int64))
    if any(b.size < k for b, k in zip(bufs, need)):   # each grown to what this call needs
        bufs = tuple(b if b.size >= k else np.empty(k, b.dtype) for b, k in zip(bufs, need))
        _scratch.bufs = bufs
    events = bufs[2][:size].reshape(G, n)
    events[...] = 0
    return (bufs[0][:size * 4].reshape(G, n, 4),
            bufs[1][:G * r * RECORD_WIDTH].reshape(G, r, RECORD_WIDTH), events)


@functools.lru_cache(maxsize=64)
def fills_out(road_type: type) -> bool:
    """Whether a road's ``sample_block`` takes ``out=`` (every `Road` of road_profile): it then
    writes a call's buffer row itself; any other road's rows are copied there."""
    try:
        return 'out' in inspect.signature(road_type.sample_block).parameters
    except (TypeError, ValueError):
        return False


def keeps_no_blocks(sinks) -> bool:
    """True when every sink declares ``keeps_blocks = False``: it takes what it needs from a
    block inside ``write_block`` and holds no view of it after (the metrics, a tone fit, a
    progress bar).  A sink that says nothing may keep its blocks (`RunBuffer` does)."""
    return all(getattr(s, 'keeps_blocks', True) is False for s in sinks)


@dataclass
class Lane:
    """One vehicle of a batch: its cores, its sinks, how many steps it runs."""

    road: object
    """with ``sample(t)``; with ``sample_block(k0, n, dt)`` it can be compiled"""
    plant: Plant
    controller: object
    """with ``update(t, meas, dt)``; with ``kernel_args(dt)`` it can be compiled"""
    steps: int
    sinks: list = field(default_factory=list)
    """objects with ``write_block(RunData)`` (`stepwise.as_sinks`)"""
    command_timeout: float = 0.02
    """watchdog timeout [s] of the command gate (unbatched plants only)"""
    stats: GraphStats = field(default_factory=GraphStats)

    @property
    def compiled(self) -> bool:
        """True when road, plant and controller all have kernels."""
        return (np.ndim(self.plant.x) == 1 and hasattr(self.road, 'sample_block')
                and hasattr(self.controller, 'kernel_args'))


def _deliver(lane: Lane, block: RunData | None, steps: int, code: int, k0: int, dt: float) -> None:
    """Count the block's steps and hand it to the lane's sinks (`block` None: the loop took
    what its one sink needs inside the call)."""
    lane.stats.steps += steps
    if steps and block is not None:
        for sink in lane.sinks:
            sink.write_block(block)
    if code >= 0:
        lane.stats.nonfinite = nonfinite_line((k0 + steps) * dt, code)


def _run_stepwise(lane: Lane, should_stop, block_steps: int) -> None:
    """One lane without kernels, block by block through `python_block`."""
    plant = lane.plant
    gate = (None if np.ndim(plant.x) > 1
            else CommandGate(plant.params.force_limit, lane.command_timeout))
    while lane.stats.steps < lane.steps and lane.stats.nonfinite is None:
        if should_stop():
            lane.stats.interrupted = True
            return
        k0 = plant.k
        block, steps, code = python_block(lane.road, plant, lane.controller, gate,
                                          min(block_steps, lane.steps - lane.stats.steps),
                                          lane.stats)
        _deliver(lane, block, steps, code, k0, plant.dt)


def _fused(lane: Lane):
    """The metrics window of a lane whose one sink is a metrics accumulator that lets the
    loop take its statistics (``fused()``: `MetricsAccumulator.fused`), else None."""
    if len(lane.sinks) != 1 or not hasattr(lane.sinks[0], 'fused'):
        return None
    return lane.sinks[0].fused()


def _signature(lane: Lane) -> tuple:
    """What lanes batched together share: kind, dt and the sizes of the controller's rows."""
    dt = lane.plant.dt
    kind, p, s = lane.controller.kernel_args(dt)
    return int(kind), dt, np.shape(p), np.shape(s)


def _run_compiled(lanes: Sequence[Lane], should_stop, block_steps: int) -> None:
    """Lanes of one `_signature` through `run_block`, a slice of the batch per call."""
    dt = lanes[0].plant.dt
    args = [lane.controller.kernel_args(dt) for lane in lanes]
    kind = int(args[0][0])
    cp = np.array([a[1] for a in args], dtype=float)
    cs = np.array([a[2] for a in args], dtype=float)
    c = np.array([lane.plant.params.vector for lane in lanes])
    x = np.array([lane.plant.x for lane in lanes], dtype=float)
    ua = np.array([lane.plant.u for lane in lanes], dtype=float)
    gates = [CommandGate(lane.plant.params.force_limit, lane.command_timeout) for lane in lanes]
    g = np.array([gate.state for gate in gates])
    timeout = np.array([gate.timeout for gate in gates])
    flim = np.array([gate.force_limit for gate in gates])
    k = np.array([lane.plant.k for lane in lanes], dtype=np.int64)
    left = np.array([lane.steps for lane in lanes], dtype=np.int64)
    active = [j for j in range(len(lanes)) if left[j] > 0]
    reuse = all(keeps_no_blocks(lane.sinks) for lane in lanes)
    fused = [_fused(lane) for lane in lanes]
    fuse = all(f is not None for f in fused)   # every metric taken inside the loop
    fills = [fills_out(type(lane.road)) for lane in lanes]
    try:
        while active:
            b = int(min(block_steps, left[active].max()))
            size = call_vehicles(b)
            for a in range(0, len(active), size):
                if should_stop():
                    for j in active:
                        lanes[j].stats.interrupted = True
                    return
                idx = np.array(active[a:a + size], dtype=np.int64)
                count = np.minimum(left[idx], b)
                road, rec, events = call_buffers(idx.size, b, reuse,
                                                 min(FUSED_ROWS, b) if fuse else None)
                for q, j in enumerate(idx.tolist()):
                    n = int(count[q])
                    if fills[j]:   # the road writes the call's row itself: no copy
                        lanes[j].road.sample_block(int(k[j]), n, dt, out=road[q, :n])
                    else:
                        road[q, :n] = lanes[j].road.sample_block(int(k[j]), n, dt)
                    road[q, n:] = 0.0   # a held vehicle's steps: finite, never recorded
                result = np.empty((idx.size, 2), dtype=np.int64)
                rejected = g[idx, 4].copy()
                windows = [fused[j] for j in idx.tolist()] if fuse else None
                win = stacked(windows, b, rec.shape[1]) if fuse else None
                run_block(kind, cp, cs, c, x, ua, g, road, idx, k, count, dt, timeout, flim,
                          rec, events, result, win)
                if fuse:
                    unstack(windows, win)
                for q, j in enumerate(idx.tolist()):
                    lane, (steps, code), k0 = lanes[j], result[q].tolist(), int(k[j])
                    lane.stats.rejected_commands += int(g[j, 4] - rejected[q])
                    for i in np.flatnonzero(events[q, :steps]).tolist():
                        lane.stats.watchdog_events.append(((k0 + i) * dt, bool(events[q, i] == 1)))
                    k[j] += steps
                    left[j] = 0 if code >= 0 else left[j] - steps
                    lane.plant.x, lane.plant.u, lane.plant.k = x[j].copy(), ua[j].copy(), int(k[j])
                    if fuse:   # the loop took the metrics: the accumulator counts them
                        lane.sinks[0].took(k0 * dt, win[10][q, :steps], win[11][q, :steps])
                        _deliver(lane, None, steps, code, k0, dt)
                    else:
                        _deliver(lane, RunData.from_record(rec[q, :steps], copy=False), steps,
                                 code, k0, dt)
            active = [j for j in active if left[j] > 0]
    finally:
        for j, a in enumerate(args):   # the controllers' own state follows, as a run alone's
            a[2][...] = cs[j]


def run_graphs(lanes: Sequence[Lane], should_stop: Callable[[], bool] | None = None,
               block_steps: int = BLOCK_STEPS) -> list[GraphStats]:
    """Run every lane to its `steps`; returns each lane's `GraphStats`, in order.

    Compiled lanes of one kind, dt and controller row sizes run together; the
    others one at a time.  `should_stop()`, polled before every compiled call
    (at most `CALL_VEHICLE_STEPS` vehicle-steps) and once after the last,
    ends the batch early and cleanly: every lane not finished is marked
    interrupted (and every lane when the stop came during the last call).
    """
    stop = should_stop or (lambda: False)
    groups: dict = {}
    for j, lane in enumerate(lanes):
        groups.setdefault(_signature(lane) if lane.compiled else ('python', j), []).append(lane)
    for key, group in groups.items():
        if any(lane.stats.interrupted for lane in lanes):
            for lane in group:
                lane.stats.interrupted = True
        elif key[0] == 'python':
            _run_stepwise(group[0], stop, block_steps)
        else:
            _run_compiled(group, stop, block_steps)
    if should_stop is not None and should_stop():
        for lane in lanes:   # asked while the sinks took the last block (a live view waiting
            if lane.stats.nonfinite is None:   # for its client): a stop all the same
                lane.stats.interrupted = True
    return [lane.stats for lane in lanes]


def run_graph(road, plant: Plant, controller, duration: float, sinks=None,
              should_stop=None, command_timeout: float = 0.02,
              block_steps: int = BLOCK_STEPS) -> GraphStats:
    """Run the closed loop of one vehicle for `duration` seconds: the batch of one.

    Parameters
    ----------
    road : object with ``sample(t) -> (z, z_rate)``
        Road heights and rates under [front, rear] [m, m/s]; with
        ``sample_block(k0, n, dt)`` (every road of road_profile) it is sampled a block at a time.
    plant : Plant
    controller : object with ``update(t, meas, dt) -> u``
        With ``kernel_args(dt)`` (every registry controller) the loop is compiled.
    duration : float
        Simulated time [s]; samples at t = 0, dt, ..., < duration.
    sinks : sink, sequence of sinks, or None
        Each receives consecutive blocks as `RunData` through ``write_block``
        (an object with only the per-step ``record(t, road, road_rate, outputs,
        x, u)`` is fed row by row).
    should_stop : callable returning bool, optional
        Polled before every block and once after the last; True ends the run early and
        cleanly (Ctrl-C), and marks it interrupted even when it came during the last block.
    command_timeout : float
        Watchdog timeout [s] of the command gate (unbatched plants only).
    block_steps : int
        Steps per block.

    Returns
    -------
    GraphStats
        ``nonfinite`` says where the run stopped on a non-finite state or
        output; the sinks have every step before it.
    """
    lane = Lane(road, plant, controller, int(round(duration / plant.dt)), as_sinks(sinks),
                command_timeout)
    return run_graphs([lane], should_stop, block_steps)[0]
