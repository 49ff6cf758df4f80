"""Fixed-step integrators with the python-control argument order ``(f, t, x, u, dt, params)``."""

from __future__ import annotations

import numpy as np

from halfcar_plant.jit import kernel
from halfcar_plant.model import derivatives_into


def rk4_step(f, t, x, u, dt, params):
    """One classical fourth-order Runge-Kutta step of ``dx/dt = f(t, x, u, params)``.

    `u` is held constant over the step (zero-order hold, SPEC section 3).
    Returns the new state; `x` is not modified.
    """
    h2 = 0.5 * dt
    k1 = f(t, x, u, params)
    k2 = f(t + h2, x + h2 * k1, u, params)
    k3 = f(t + h2, x + h2 * k2, u, params)
    k4 = f(t + dt, x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


@kernel
def rk4_halfcar(x, w, c, dt, out):
    """`rk4_step` of the half-car (`model.derivatives_into`) for one vehicle, into `out` (8,).

    The same arithmetic as `rk4_step`, element by element (`rk4_halfcar_into`
    with its four stage buffers allocated here); `out` may not be `x`.
    """
    rk4_halfcar_into(x, w, c, dt, out, np.empty((4, x.shape[0])))


@kernel
def rk4_halfcar_into(x, w, c, dt, out, k):
    """`rk4_halfcar` with the stage buffers `k` (4, 8) given: no allocation (the graph loop)."""
    n = x.shape[0]
    h2 = 0.5 * dt
    k1 = k[0]
    k2 = k[1]
    k3 = k[2]
    k4 = k[3]
    derivatives_into(x, w, c, k1)
    for i in range(n):
        out[i] = x[i] + h2 * k1[i]
    derivatives_into(out, w, c, k2)
    for i in range(n):
        out[i] = x[i] + h2 * k2[i]
    derivatives_into(out, w, c, k3)
    for i in range(n):
        out[i] = x[i] + dt * k3[i]
    derivatives_into(out, w, c, k4)
    h6 = dt / 6.0
    for i in range(n):
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
