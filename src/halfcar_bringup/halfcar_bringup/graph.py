"""The embedded graph: road, plant and controller cores wired in one process.

The causality is that of SPEC section 3, identical to the ROS graph in
lockstep mode: at step k the road gives its sample at t_k, the plant its
outputs at t_k, the controller answers with u_k, and the plant integrates
t_k -> t_k+1 with u_k and the road sample at t_k held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from halfcar_controller.base import Measurement
from halfcar_plant.plant import CommandGate, Plant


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


def run_graph(road, plant: Plant, controller, duration: float, recorder=None,
              should_stop=None, command_timeout: float = 0.02) -> GraphStats:
    """Run the closed loop for `duration` seconds.

    Parameters
    ----------
    road : object with ``sample(t) -> (z, z_rate)``
        Road heights and rates under [front, rear] [m, m/s].
    plant : Plant
    controller : object with ``update(t, meas, dt) -> u``
    duration : float
        Simulated time [s]; samples at t = 0, dt, ..., < duration.
    recorder : object with ``record(t, road, road_rate, outputs, x, u)``, optional
        Receives every step (a bag writer or a `RunBuffer`).
    should_stop : callable returning bool, optional
        Polled every step; True ends the run early and cleanly (Ctrl-C).
    command_timeout : float
        Watchdog timeout [s] of the command gate (unbatched runs only).

    Returns
    -------
    GraphStats
    """
    dt = plant.dt
    n = int(round(duration / dt))
    batched = np.ndim(plant.x) > 1
    gate = None if batched else CommandGate(plant.params.force_limit, command_timeout)
    stats = GraphStats()
    for _ in range(n):
        if should_stop is not None and should_stop():
            stats.interrupted = True
            break
        t = plant.t
        z, z_rate = road.sample(t)
        out = plant.outputs(z)
        u = controller.update(t, measurement(out), dt)
        if gate is not None:
            if not gate.accept(u, t):
                stats.rejected_commands += 1
            u, changed = gate.command(t)
            if changed:
                stats.watchdog_events.append((t, gate.tripped))
        if recorder is not None:
            recorder.record(t, z, z_rate, out, plant.x, u)
        plant.step(u, z)
        stats.steps += 1
    return stats


def steady_state_start(duration: float, fraction: float = 0.5) -> float:
    """Start of the window treated as steady state [s] (the paper's t >= 5 s of 10 s)."""
    return math.floor(duration * fraction)
