"""The closed loop one step at a time, through the objects' own methods, and what it shares
with the compiled loop (`graph`): the run's `GraphStats`, the sinks' interface, the line of a
non-finite stop.

Roads, plants or controllers without kernels (a test double, a batched `Plant`, a controller
with no compiled law, such as one that calls a QP solver) run here, one vehicle at a time,
with the causality of SPEC section 3; a test asserts the bits equal the compiled loop's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from halfcar_plant.model import NOUTPUTS, NSTATES, OUTPUT_NAMES, STATE_NAMES, Outputs
from halfcar_plant.rundata import Measurement, RunBuffer, RunData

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


def nonfinite_line(t: float, code: int) -> str:
    """The line of `GraphStats.nonfinite`: state x[code], or output code - 8, at `t` [s]."""
    what = (f'state {STATE_NAMES[code]}' if code < NSTATES
            else f'output {_OUTPUT_LABELS[code - NSTATES]}')
    return f't = {t:.6f} s: {what} is not finite; the run stopped there'


def python_block(road, plant, controller, gate, n, stats):
    """The compiled loop's block one step at a time through the objects' own methods.

    Returns ``(block, steps done, non-finite code)`` as the compiled loop does.
    """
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
