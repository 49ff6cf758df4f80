"""The plant as a stepping object: state, command gate, watchdog, RK4 at 1 kHz.

This is the logic of ``plant_node`` without ROS: the node and the embedded
graph both drive a `Plant`, so both integrate the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from .integrators import rk4_step
from .model import NSTATES, Outputs, VehicleParams, derivatives, outputs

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


class CommandGate:
    """The latest valid actuator command, with the watchdog of SPEC section 3.

    A command is accepted only when finite (else it is counted in `rejected`),
    clamped to ``+-force_limit``, and expires `timeout` seconds (sim time)
    after its stamp: the plant then applies u = 0, the passive car.
    """

    def __init__(self, force_limit: float, timeout: float):
        self.force_limit = float(force_limit)
        self.timeout = float(timeout)
        self.u = np.zeros(2)
        self.stamp = -math.inf
        self.rejected = 0
        self.tripped = False

    def accept(self, u, stamp: float) -> bool:
        """Take a new command `u` = [u1, u2] [N] stamped `stamp` [s]; False if rejected."""
        values = np.asarray(u, dtype=float).tolist()
        if len(values) != 2 or not all_finite(values):
            self.rejected += 1
            return False
        lim = self.force_limit
        self.u = np.array([min(max(v, -lim), lim) for v in values])
        self.stamp = float(stamp)
        return True

    def command(self, t: float) -> tuple[np.ndarray, bool]:
        """Force to apply at time `t` [s] and whether the watchdog just changed state.

        Returns ``(u, changed)``; `changed` is True on the step where the
        watchdog trips or recovers, so the caller can say so once.
        """
        stale = t - self.stamp > self.timeout + 1e-12
        changed = stale != self.tripped
        self.tripped = stale
        return (np.zeros(2) if stale else self.u), changed


class Plant:
    """Half-car integrated with RK4 at a fixed step.

    Parameters
    ----------
    params : VehicleParams
    dt : float
        Step [s]; 1e-3 for the paper's 1 kHz.
    x0 : array, optional
        Initial state (8,); static equilibrium on a flat road by default.
    """

    def __init__(self, params: VehicleParams, dt: float = 1e-3, x0=None):
        self.params = params
        self.dt = float(dt)
        self.k = 0
        self.x = np.zeros(NSTATES) if x0 is None else np.array(x0, dtype=float)
        self.u = np.zeros((2,) + self.x.shape[1:])

    @property
    def t(self) -> float:
        """Time of the current state [s], k * dt (no accumulated rounding)."""
        return self.k * self.dt

    def outputs(self, road) -> Outputs:
        """Outputs at the current state on road heights `road` = [z01, z02] [m].

        Accelerations use the force applied over the last step: the value an
        accelerometer reads at t_k, before the answer to this sample acts.
        """
        w = np.concatenate([self.u, np.asarray(road, dtype=float)])
        return outputs(self.x, w, self.params)

    def step(self, u, road) -> None:
        """Integrate t_k -> t_k+1 with force `u` and road `road` held (ZOH)."""
        lim = self.params.force_limit
        self.u = np.minimum(np.maximum(u, -lim), lim)
        w = np.concatenate([self.u, np.asarray(road, dtype=float)])
        self.x = rk4_step(derivatives, self.t, self.x, w, self.dt, self.params)
        self.k += 1
