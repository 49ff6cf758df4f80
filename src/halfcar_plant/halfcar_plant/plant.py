"""The plant as a stepping object: state, command gate, watchdog, RK4 at 1 kHz.

This is the logic of ``plant_node`` without ROS: the node and the embedded
graph both drive a `Plant`, so both integrate the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from halfcar_plant.integrators import rk4_halfcar, rk4_step
from halfcar_plant.jit import kernel
from halfcar_plant.model import (NOUTPUTS, NSTATES, Outputs, VehicleParams, derivatives, outputs,
                    outputs_into, unpack_outputs)

NS_PER_S = 1_000_000_000
"""Stamps are integer nanoseconds, as in ``builtin_interfaces/Time`` and MCAP log times."""


def step_ns(k: int, rate_hz: int) -> int:
    """Stamp [ns] of step `k` on the grid t_k = k / rate_hz, rounded to the nanosecond."""
    return (2 * k * NS_PER_S + rate_hz) // (2 * rate_hz)


def ns_step(ns: int, rate_hz: int) -> int:
    """Step index of stamp `ns` [ns] on the rate_hz grid (nearest)."""
    return (2 * ns * rate_hz + NS_PER_S) // (2 * NS_PER_S)


def all_finite(values) -> bool:
    """True when every element of `values` is a finite number."""
    return all(math.isfinite(v) for v in values)


GATE_STATE = ('u1', 'u2', 'stamp', 'tripped', 'rejected')
"""Layout of the command gate's state vector (float64, 5): the kernels' view of `CommandGate`."""


@kernel(nrt=False)
def gate_accept(g, u1, u2, stamp, force_limit):
    """Take command (u1, u2) [N] stamped `stamp` [s] into gate state `g`; False if non-finite.

    A rejected command is counted in ``g[4]``; an accepted one is clamped to
    ``+-force_limit``.
    """
    if not (math.isfinite(u1) and math.isfinite(u2)):
        g[4] += 1.0
        return False
    g[0] = min(max(u1, -force_limit), force_limit)
    g[1] = min(max(u2, -force_limit), force_limit)
    g[2] = stamp
    return True


@kernel(nrt=False)
def gate_command(g, t, timeout):
    """Watchdog at time `t` [s]: ``(stale, changed)``; apply u = 0 when stale, else g[0:2]."""
    stale = t - g[2] > timeout + 1e-12
    changed = stale != (g[3] != 0.0)
    g[3] = 1.0 if stale else 0.0
    return stale, changed


class CommandGate:
    """The latest valid actuator command, with the watchdog of SPEC section 3.

    A command is accepted only when finite (else it is counted in `rejected`),
    clamped to ``+-force_limit``, and expires `timeout` seconds (sim time)
    after its stamp: the plant then applies u = 0, the passive car.  The state
    lives in one float64 vector (`GATE_STATE`) that the compiled graph loop
    advances with the same kernels.
    """

    def __init__(self, force_limit: float, timeout: float):
        self.force_limit = float(force_limit)
        self.timeout = float(timeout)
        self.state = np.array([0.0, 0.0, -math.inf, 0.0, 0.0])

    @property
    def u(self) -> np.ndarray:
        """The accepted command [N] (2,)."""
        return self.state[:2].copy()

    @property
    def stamp(self) -> float:
        """Stamp of the accepted command [s] (-inf before the first)."""
        return float(self.state[2])

    @property
    def tripped(self) -> bool:
        """True while the watchdog applies u = 0."""
        return bool(self.state[3])

    @property
    def rejected(self) -> int:
        """Number of rejected (non-finite or malformed) commands."""
        return int(self.state[4])

    def accept(self, u, stamp: float) -> bool:
        """Take a new command `u` = [u1, u2] [N] stamped `stamp` [s]; False if rejected."""
        values = np.asarray(u, dtype=float).reshape(-1)
        if values.shape != (2,):
            self.state[4] += 1.0
            return False
        return bool(gate_accept(self.state, float(values[0]), float(values[1]), float(stamp),
                                self.force_limit))

    def command(self, t: float) -> tuple[np.ndarray, bool]:
        """Force to apply at time `t` [s] and whether the watchdog just changed state.

        Returns ``(u, changed)``; `changed` is True on the step where the
        watchdog trips or recovers, so the caller can say so once.
        """
        stale, changed = gate_command(self.state, float(t), self.timeout)
        return (np.zeros(2) if stale else self.state[:2].copy()), bool(changed)


class Plant:
    """Half-car integrated with RK4 at a fixed step.

    Parameters
    ----------
    params : VehicleParams
    dt : float
        Step [s]; 1e-3 for the paper's 1 kHz.
    x0 : array, optional
        Initial state (8,); static equilibrium on a flat road by default.
        (8, N) with a batched `params` integrates N vehicles.
    """

    def __init__(self, params: VehicleParams, dt: float = 1e-3, x0=None):
        self.params = params
        self.dt = float(dt)
        self.k = 0
        self.x = np.zeros(NSTATES) if x0 is None else np.array(x0, dtype=float)
        self.u = np.zeros((2,) + self.x.shape[1:])
        self._w = np.zeros(4)

    @property
    def t(self) -> float:
        """Time of the current state [s], k * dt (no accumulated rounding)."""
        return self.k * self.dt

    def outputs(self, road) -> Outputs:
        """Outputs at the current state on road heights `road` = [z01, z02] [m].

        Accelerations use the force applied over the last step: the value an
        accelerometer reads at t_k, before the answer to this sample acts.
        """
        if self.x.ndim == 1:
            w = self._w
            w[0], w[1] = self.u[0], self.u[1]
            w[2], w[3] = road[0], road[1]
            out = np.empty(NOUTPUTS)
            outputs_into(self.x, w, self.params.vector, out)
            return unpack_outputs(out)
        w = np.concatenate([self.u, np.asarray(road, dtype=float)])
        return outputs(self.x, w, self.params)

    def step(self, u, road) -> None:
        """Integrate t_k -> t_k+1 with force `u` and road `road` held (ZOH)."""
        lim = self.params.force_limit
        if self.x.ndim == 1:
            lim = float(lim)
            u1 = min(max(float(u[0]), -lim), lim)
            u2 = min(max(float(u[1]), -lim), lim)
            self.u = np.array([u1, u2])
            w = self._w
            w[0], w[1], w[2], w[3] = u1, u2, road[0], road[1]
            x = np.empty(NSTATES)
            rk4_halfcar(self.x, w, self.params.vector, self.dt, x)
            self.x = x
        else:
            self.u = np.minimum(np.maximum(u, -lim), lim)
            w = np.concatenate([self.u, np.asarray(road, dtype=float)])
            self.x = rk4_step(derivatives, self.t, self.x, w, self.dt, self.params)
        self.k += 1
