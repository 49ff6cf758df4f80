"""The embedded graph: road, plant and controller cores wired in one process.

The causality is that of SPEC section 3, identical to the ROS graph in
lockstep mode: at step k the road gives its sample at t_k, the plant its
outputs at t_k, the controller answers with u_k, and the plant integrates
t_k -> t_k+1 with u_k and the road sample at t_k held.

Runs go in blocks of steps: the road's samples for a block are computed at
once (the road is open loop), then one compiled loop (`run_block`) does
outputs -> controller -> command gate -> RK4 for every step of the block and
hands the block to the sinks as a `RunData`.  Roads, plants or controllers
without kernels (a test double, a batched plant) take the same path one step
at a time in Python (`_python_block`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from halfcar_controller.ipid import ipid_step
from halfcar_controller.mfaflc import mfaflc_step
from halfcar_controller.pid import pid_step
from halfcar_controller.policy import policy_step
from halfcar_plant.integrators import rk4_halfcar_into
from halfcar_plant.jit import kernel
from halfcar_plant.model import (NOUTPUTS, NSTATES, OUTPUT_NAMES, STATE_NAMES, Outputs,
                                 outputs_into)
from halfcar_plant.plant import CommandGate, Plant, gate_accept, gate_command

from halfcar_plant.rundata import (REC_FORCE, REC_OUTPUTS, REC_ROAD, REC_STATE, REC_T,
                                   RECORD_WIDTH, Measurement, RunBuffer, RunData)

BLOCK_STEPS = 1000
"""Steps per block handed to the sinks (1 s of simulated time at 1 kHz)."""

_OUTPUT_LABELS = ('heave_acc', 'pitch_acc') + tuple(
    f'{name}[{c}]' for name in OUTPUT_NAMES[2:] for c in ('front', 'rear'))


def measurement(out) -> Measurement:
    """What a controller sees of the outputs (``body/corners``, ``suspension/deflection``)."""
    return Measurement(out.corner_pos, out.corner_vel, out.corner_acc,
                       out.deflection, out.deflection_rate)


@dataclass
class GraphStats:
    """What happened in a run besides the signals."""

    steps: int = 0
    rejected_commands: int = 0
    """non-finite controller outputs, rejected by the plant's command gate"""
    interrupted: bool = False
    watchdog_events: list = field(default_factory=list)
    """(t, tripped) each time the watchdog changed state"""
    nonfinite: str | None = None
    """None, or one line: at which t which state or output went non-finite (the run stopped)"""


@kernel
def controller_step(kind, p, s, m, dt, u):
    """Dispatch to the controller kernel of `kind` (0 passive, 1 PID, 2 iPID, 3 MFAFLC)."""
    if kind == 1:
        pid_step(p, s, m, dt, u)
    elif kind == 2:
        ipid_step(p, s, m, dt, u)
    elif kind == 3:
        mfaflc_step(p, s, m, dt, u)
    elif kind == 4:   # a policy file (halfcar_controller.policy)
        policy_step(p, s, m, dt, u)
    else:
        u[0] = 0.0
        u[1] = 0.0


@kernel(nogil=True)
def run_block(kind, cp, cs, c, x, u_applied, g, road, k0, dt, timeout, force_limit, rec, events):
    """Closed loop over the rows of `road` (n, 4); returns ``(steps done, non-finite code)``.

    Per step: outputs at t_k (`outputs_into`, with the force of the last
    step), controller (`controller_step`), gate (`gate_accept`,
    `gate_command`), RK4 with the road sample held.  `x` (8,) and
    `u_applied` (2,) are advanced in place; row i of `rec` (n, RECORD_WIDTH)
    receives the RunData row of step i; ``events[i]`` is 1 when the watchdog
    trips there, 2 when it recovers, else 0.  The code is -1, or j < 8 for a
    non-finite state x[j], or 8 + j for a non-finite output j; that step is
    not recorded.
    """
    w = np.empty(4)
    out = np.empty(NOUTPUTS)
    u = np.empty(2)
    xn = np.empty(NSTATES)
    stages = np.empty((4, NSTATES))
    n = road.shape[0]
    for i in range(n):
        t = (k0 + i) * dt
        for j in range(NSTATES):
            if not math.isfinite(x[j]):
                return i, j
        w[0] = u_applied[0]
        w[1] = u_applied[1]
        w[2] = road[i, 0]
        w[3] = road[i, 1]
        outputs_into(x, w, c, out)
        for j in range(NOUTPUTS):
            if not math.isfinite(out[j]):
                return i, NSTATES + j
        controller_step(kind, cp, cs, out[2:12], dt, u)
        gate_accept(g, u[0], u[1], t, force_limit)
        stale, changed = gate_command(g, t, timeout)
        events[i] = (1 if stale else 2) if changed else 0
        u1 = 0.0 if stale else g[0]
        u2 = 0.0 if stale else g[1]
        rec[i, REC_T] = t
        for j in range(4):
            rec[i, REC_ROAD + j] = road[i, j]
        for j in range(NOUTPUTS):
            rec[i, REC_OUTPUTS + j] = out[j]
        for j in range(NSTATES):
            rec[i, REC_STATE + j] = x[j]
        rec[i, REC_FORCE] = u1
        rec[i, REC_FORCE + 1] = u2
        u_applied[0] = min(max(u1, -force_limit), force_limit)
        u_applied[1] = min(max(u2, -force_limit), force_limit)
        w[0] = u_applied[0]
        w[1] = u_applied[1]
        rk4_halfcar_into(x, w, c, dt, xn, stages)
        for j in range(NSTATES):
            x[j] = xn[j]
    return n, -1


class _RecordSink:
    """Feeds a block to an object that only has the per-step ``record(t, road, ...)``."""

    def __init__(self, recorder):
        self.recorder = recorder

    def write_block(self, block: RunData) -> None:
        record = self.recorder.record
        x = np.concatenate([block.position, block.velocity], axis=1)
        for i in range(len(block)):
            out = Outputs(float(block.heave_acc[i]), float(block.pitch_acc[i]),
                          block.corner_pos[i], block.corner_vel[i], block.corner_acc[i],
                          block.deflection[i], block.deflection_rate[i],
                          block.tyre_deflection[i], block.tyre_load[i])
            record(float(block.t[i]), block.road[i], block.road_rate[i], out, x[i],
                   block.force[i])


def as_sinks(sinks) -> list:
    """One sink, a sequence of sinks (None entries skipped) or None, as a list of objects with
    ``write_block``."""
    if sinks is None:
        return []
    items = list(sinks) if isinstance(sinks, (list, tuple)) else [sinks]
    items = [s for s in items if s is not None]
    return [s if hasattr(s, 'write_block') else _RecordSink(s) for s in items]


def _compiled(road, plant, controller) -> bool:
    return (np.ndim(plant.x) == 1 and hasattr(road, 'sample_block')
            and hasattr(controller, 'kernel_args'))


def _nonfinite_line(t: float, code: int) -> str:
    what = (f'state {STATE_NAMES[code]}' if code < NSTATES
            else f'output {_OUTPUT_LABELS[code - NSTATES]}')
    return f't = {t:.6f} s: {what} is not finite; the run stopped there'


def run_graph(road, plant: Plant, controller, duration: float, sinks=None,
              should_stop=None, command_timeout: float = 0.02,
              block_steps: int = BLOCK_STEPS) -> GraphStats:
    """Run the closed loop for `duration` seconds.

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
        Watchdog timeout [s] of the command gate (unbatched runs only).
    block_steps : int
        Steps per block.

    Returns
    -------
    GraphStats
        ``nonfinite`` says where the run stopped on a non-finite state or
        output; the sinks have every step before it.
    """
    dt = plant.dt
    n = int(round(duration / dt))
    sinks = as_sinks(sinks)
    stats = GraphStats()
    compiled = _compiled(road, plant, controller)
    batched = np.ndim(plant.x) > 1
    gate = None if batched else CommandGate(plant.params.force_limit, command_timeout)
    if compiled:
        kind, cp, cs = controller.kernel_args(dt)
        x = np.array(plant.x, dtype=float)
        u_applied = np.array(plant.u, dtype=float)
        lim = float(plant.params.force_limit)
        events = np.zeros(block_steps, dtype=np.int64)
    done = 0
    while done < n:
        if should_stop is not None and should_stop():
            stats.interrupted = True
            break
        b = min(block_steps, n - done)
        k0 = plant.k
        if compiled:
            rejected = gate.rejected
            samples = road.sample_block(k0, b, dt)
            rec = np.empty((b, RECORD_WIDTH))   # each block its own rows: the sinks get views
            steps, code = run_block(kind, cp, cs, plant.params.vector, x, u_applied, gate.state,
                                    samples, k0, dt, gate.timeout, lim, rec, events)
            stats.rejected_commands += gate.rejected - rejected
            for i in np.flatnonzero(events[:steps]).tolist():
                stats.watchdog_events.append(((k0 + i) * dt, bool(events[i] == 1)))
            plant.x = x.copy()
            plant.u = u_applied.copy()
            plant.k = k0 + steps
            block = RunData.from_record(rec[:steps], copy=False)
        else:
            block, steps, code = _python_block(road, plant, controller, gate, b, stats)
        stats.steps += steps
        done += steps
        if steps:
            for sink in sinks:
                sink.write_block(block)
        if code >= 0:
            stats.nonfinite = _nonfinite_line((k0 + steps) * dt, code)
            break
    if (not stats.interrupted and stats.nonfinite is None and should_stop is not None
            and should_stop()):
        stats.interrupted = True   # asked while the sinks took the last block (a live view
        #                            waiting for its client): a stop all the same
    return stats


def _python_block(road, plant, controller, gate, n, stats):
    """`run_block` one step at a time through the objects' own methods (no kernels needed)."""
    buf = RunBuffer()
    dt = plant.dt
    for i in range(n):
        t = plant.t
        x_bad = np.flatnonzero(~np.isfinite(np.reshape(plant.x, (NSTATES, -1))).all(axis=1))
        if x_bad.size:
            return buf.data(), i, int(x_bad[0])
        z, z_rate = road.sample(t)
        out = plant.outputs(z)
        flat = np.concatenate([np.reshape(v, (-1,) + np.shape(plant.x)[1:])
                               for v in out], axis=0)
        o_bad = np.flatnonzero(~np.isfinite(flat.reshape(NOUTPUTS, -1)).all(axis=1))
        if o_bad.size:
            return buf.data(), i, NSTATES + int(o_bad[0])
        u = controller.update(t, measurement(out), dt)
        if gate is not None:
            if not gate.accept(u, t):
                stats.rejected_commands += 1
            u, changed = gate.command(t)
            if changed:
                stats.watchdog_events.append((t, gate.tripped))
        buf.record(t, z, z_rate, out, plant.x, u)
        plant.step(u, z)
    return buf.data(), n, -1
