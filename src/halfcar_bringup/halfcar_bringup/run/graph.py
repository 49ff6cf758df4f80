"""The embedded graph: road, plant and controller cores wired in one process, for one vehicle
or a batch of them.

The causality is that of SPEC section 3, identical to the ROS graph in
lockstep mode: at step k the road gives its sample at t_k, the plant its
outputs at t_k, the controller answers with u_k, and the plant integrates
t_k -> t_k+1 with u_k and the road sample at t_k held.

Runs go in blocks of steps.  A batch (`run_graphs`: lanes, one per vehicle)
keeps every vehicle's state, controller state and command gate as one row of
an array; per block the roads give their samples (open loop), then one
compiled call (`run_block`) does outputs -> controller -> command gate -> RK4
for every step of every vehicle of a slice of the batch (`vector_block`: the
plant across vehicles, the controllers and gates per vehicle between; the
same arithmetic for each vehicle as for a run alone, so each vehicle's bits
are its single run's), and each vehicle's block goes to its own sinks as a
`RunData` of views.  A single run (`run_graph`) is the batch of one.  Lanes
whose road, plant or controller have no kernels (a test double, a batched
plant, a controller without a compiled law) run one at a time in Python
(`stepwise.python_block`).  Choices and figures: docs/kernels.md ("The
batched loop").
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from halfcar_controller.ipid import ipid_step
from halfcar_controller.mfaflc import mfaflc_step
from halfcar_controller.pid import pid_step
from halfcar_controller.policy import policy_step
from halfcar_controller.skyhook import sky_step
from halfcar_controller.statespace import statespace_step
from halfcar_plant.jit import kernel
from halfcar_plant.lanes import (copy_lanes, outputs_lanes, redo_outputs, redo_rk4, rk4_lanes,
                                 rows8, rows16)
from halfcar_plant.model import NOUTPUTS, NSTATES
from halfcar_plant.plant import CommandGate, Plant, gate_accept, gate_command
from halfcar_plant.rundata import (REC_FORCE, REC_OUTPUTS, REC_ROAD, REC_STATE, REC_T,
                                   RECORD_WIDTH, RunData)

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


VECTOR_WORK = 6 + 6 * NSTATES + NOUTPUTS
"""Scalars of `vector_block`'s work array: u (2), x, w (4), outputs, x next, RK4 stages (4 x 8)."""


def call_vehicles(block_steps: int) -> int:
    """Vehicles of one compiled call of `block_steps` steps."""
    return max(1, min(CALL_VEHICLES, CALL_VEHICLE_STEPS // block_steps))


_python_block = python_block   # the name the tests know

_scratch = threading.local()


def call_buffers(G: int, n: int, reuse: bool):
    """The road rows (G, n, 4), record rows (G, n, RECORD_WIDTH) and zeroed events (G, n)
    of one compiled call.

    With `reuse` (every sink of the call keeps no view of a block, `keeps_no_blocks`), they
    are this thread's, the same memory from call to call and batch to batch (as large as
    the largest call: 22 MiB for a study's 8 vehicles x 10,000 steps, 36 MiB at most, kept
    while the thread lives): a study's calls then touch no new pages (a new 20 MiB record
    each call cost the sweep ~0.4 s of system time in page faults, 2026-12-21).
    Without it, new arrays: the sinks' blocks are views of them.
    """
    if not reuse:
        return (np.empty((G, n, 4)), np.empty((G, n, RECORD_WIDTH)),
                np.zeros((G, n), dtype=np.int64))
    size = G * n
    bufs = getattr(_scratch, 'bufs', None)
    if bufs is None or bufs[2].size < size:
        bufs = (np.empty(size * 4), np.empty(size * RECORD_WIDTH), np.empty(size, np.int64))
        _scratch.bufs = bufs
    events = bufs[2][:size].reshape(G, n)
    events[...] = 0
    return (bufs[0][:size * 4].reshape(G, n, 4),
            bufs[1][:size * RECORD_WIDTH].reshape(G, n, RECORD_WIDTH), events)


def keeps_no_blocks(sinks) -> bool:
    """True when every sink declares ``keeps_blocks = False``: it takes what it needs from a
    block inside ``write_block`` and holds no view of it after (the metrics, a tone fit, a
    progress bar).  A sink that says nothing may keep its blocks (`RunBuffer` does)."""
    return all(getattr(s, 'keeps_blocks', True) is False for s in sinks)


@kernel(nrt=False)
def controller_step(kind, p, s, m, dt, u):
    """Dispatch to the controller kernel of `kind` (0 passive, 1 PID, 2 iPID, 3 MFAFLC,
    4 linear state-space: LQR, LQG, H-infinity; 5 skyhook, groundhook, hybrid; 6 a policy)."""
    if kind == 1:
        pid_step(p, s, m, dt, u)
    elif kind == 2:
        ipid_step(p, s, m, dt, u)
    elif kind == 3:
        mfaflc_step(p, s, m, dt, u)
    elif kind == 4:
        statespace_step(p, s, m, dt, u)
    elif kind == 5:
        sky_step(p, s, m, dt, u)
    elif kind == 6:   # a policy file (halfcar_controller.policy)
        policy_step(p, s, m, dt, u)
    else:
        u[0] = 0.0
        u[1] = 0.0


@kernel(nogil=True, vector=True, nrt=False)
def vector_block(kind, cp, cs, c, g, k0, timeout, force_limit, lanes, count, C, X, XN, Y, ua,
                 R, dt, rec, events, flag, m, work, result):
    """The closed loop of the vehicles ``lanes`` (G,) of a batch over a block, in one call
    without the GIL; `result` (G, 2) = (steps done, non-finite code) per vehicle.

    Per step k (t = k dt): the outputs of every vehicle at t with the force of the last
    step (`lanes.outputs_lanes`, across vehicles), then per vehicle its controller
    (`controller_step`), command gate (`gate_accept`, `gate_command`) and record row, then
    RK4 with the road sample held (`lanes.rk4_lanes`, across vehicles).  A vehicle flagged
    by either loop has that part done again by the scalar kernels (`lanes.redo_*`).

    Batch rows (one per vehicle of the batch, ``lanes[q]`` that of called vehicle q):
    controller parameters `cp` (N, P) and state `cs` (N, S), coefficients `c` (N, 12), gate
    states `g` (N, 5), first step `k0`, `timeout`, `force_limit` (N,).  Called vehicles
    (columns q): ``count[q]`` steps, coefficients `C` (12, G), state `X` (8 rows (G,),
    advanced in place; `XN` the same, work), `ua` (2, G) the applied force (advanced), road
    rows `R` (n, 4, G); row i of ``rec[q]`` (n, RECORD_WIDTH) receives the RunData row of
    step i, ``events[q, i]`` is 1 when the watchdog trips there, 2 when it recovers, else 0.
    The code is -1, or j < 8 for a non-finite state x[j], or 8 + j for a non-finite output
    j; that step is not recorded and the vehicle's state stays where it stopped.  `Y` (16
    rows (G,)), `flag` (G,), `m` (10,): work arrays.
    """
    G = lanes.shape[0]
    n = 0
    for q in range(G):
        result[q, 0] = count[q]
        result[q, 1] = -1
        n = max(n, count[q])
    held = 0   # vehicles that stopped or finished: their state is held
    for q in range(G):
        if count[q] < n:
            held += 1
    u = work[0:2]
    x = work[2:2 + NSTATES]
    w = work[2 + NSTATES:6 + NSTATES]
    out = work[6 + NSTATES:6 + NSTATES + NOUTPUTS]
    xn = work[6 + NSTATES + NOUTPUTS:6 + 2 * NSTATES + NOUTPUTS]
    stages = work[6 + 2 * NSTATES + NOUTPUTS:VECTOR_WORK].reshape(4, NSTATES)
    for i in range(n):
        flagged = outputs_lanes(X, C, ua, R, i, Y, flag)
        for q in range(G):
            if i >= result[q, 0]:
                continue
            j = lanes[q]
            if flagged and flag[q]:
                code = redo_outputs(X, c[j], ua, R, i, q, x, w, out, Y)
                if code >= 0:
                    result[q, 0] = i
                    result[q, 1] = code
                    held += 1
                    continue
            for v in range(10):
                m[v] = Y[2 + v][q]
            if kind != 0:   # a call with four arrays: 25-80 ns a vehicle-step, measured
                controller_step(kind, cp[j], cs[j], m, dt, u)
            else:
                u[0] = 0.0
                u[1] = 0.0
            t = (k0[j] + i) * dt
            gj = g[j]
            gate_accept(gj, u[0], u[1], t, force_limit[j])
            stale, changed = gate_command(gj, t, timeout[j])
            events[q, i] = (1 if stale else 2) if changed else 0
            u1 = 0.0 if stale else gj[0]
            u2 = 0.0 if stale else gj[1]
            rec[q, i, REC_T] = t
            for v in range(4):
                rec[q, i, REC_ROAD + v] = R[i, v, q]
            for v in range(NOUTPUTS):
                rec[q, i, REC_OUTPUTS + v] = Y[v][q]
            for v in range(NSTATES):
                rec[q, i, REC_STATE + v] = X[v][q]
            rec[q, i, REC_FORCE] = u1
            rec[q, i, REC_FORCE + 1] = u2
            ua[0, q] = min(max(u1, -force_limit[j]), force_limit[j])
            ua[1, q] = min(max(u2, -force_limit[j]), force_limit[j])
        flagged = rk4_lanes(X, XN, C, ua, R, i, dt, flag)
        if flagged or held:
            for q in range(G):
                if i >= result[q, 0]:
                    for v in range(NSTATES):
                        XN[v][q] = X[v][q]
                elif flag[q]:
                    redo_rk4(X, XN, c[lanes[q]], ua, R, i, dt, q, x, w, xn, stages)
        copy_lanes(XN, X, G)


@kernel(nogil=True)
def run_block(kind, cp, cs, c, x, u_applied, g, road, lanes, k0, count, dt, timeout,
              force_limit, rec, events, result):
    """`vector_block` for the vehicles ``lanes`` (G,) of a batch kept as rows, in one call
    without the GIL: their columns made, the state `x` (N, 8) and `u_applied` (N, 2) put
    back.  Batch rows as `vector_block`'s; per called vehicle q: road rows ``road[q]`` (G, n,
    4), ``count[q]`` steps, record rows ``rec[q]`` (G, n, RECORD_WIDTH), ``events[q]`` (G, n);
    ``result[q]`` = (steps done, code).

    The columns are allocated here and passed to `vector_block` as arguments of their own:
    what its ``noalias`` declaration covers (arrays made inside it would need run-time
    overlap checks), without an array unboxed from Python for each row.
    """
    G = lanes.shape[0]
    n = road.shape[1]
    X = np.empty((NSTATES, G))
    XN = np.empty((NSTATES, G))
    Y = np.empty((NOUTPUTS, G))
    C = np.empty((12, G))
    ua = np.empty((2, G))
    R = np.empty((n, 4, G))
    for q in range(G):
        j = lanes[q]
        for v in range(NSTATES):
            X[v, q] = x[j, v]
        for v in range(12):
            C[v, q] = c[j, v]
        ua[0, q] = u_applied[j, 0]
        ua[1, q] = u_applied[j, 1]
    for i in range(n):
        for v in range(4):
            for q in range(G):
                R[i, v, q] = road[q, i, v]
    vector_block(kind, cp, cs, c, g, k0, timeout, force_limit, lanes, count, C, rows8(X),
                 rows8(XN), rows16(Y), ua, R, dt, rec, events, np.empty(G, dtype=np.int64),
                 np.empty(10), np.empty(VECTOR_WORK), result)
    for q in range(G):
        j = lanes[q]
        for v in range(NSTATES):
            x[j, v] = X[v, q]
        u_applied[j, 0] = ua[0, q]
        u_applied[j, 1] = ua[1, q]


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


def _deliver(lane: Lane, block: RunData, steps: int, code: int, k0: int, dt: float) -> None:
    lane.stats.steps += steps
    if steps:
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
                road, rec, events = call_buffers(idx.size, b, reuse)
                for q, j in enumerate(idx.tolist()):
                    road[q, :count[q]] = lanes[j].road.sample_block(int(k[j]), int(count[q]), dt)
                    road[q, count[q]:] = 0.0   # a held vehicle's steps: finite, never recorded
                result = np.empty((idx.size, 2), dtype=np.int64)
                rejected = g[idx, 4].copy()
                run_block(kind, cp, cs, c, x, ua, g, road, idx, k, count, dt, timeout, flim,
                          rec, events, result)
                for q, j in enumerate(idx.tolist()):
                    lane, (steps, code), k0 = lanes[j], result[q].tolist(), int(k[j])
                    lane.stats.rejected_commands += int(g[j, 4] - rejected[q])
                    for i in np.flatnonzero(events[q, :steps]).tolist():
                        lane.stats.watchdog_events.append(((k0 + i) * dt, bool(events[q, i] == 1)))
                    k[j] += steps
                    left[j] = 0 if code >= 0 else left[j] - steps
                    lane.plant.x, lane.plant.u, lane.plant.k = x[j].copy(), ua[j].copy(), int(k[j])
                    _deliver(lane, RunData.from_record(rec[q, :steps], copy=False), steps, code,
                             k0, dt)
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
