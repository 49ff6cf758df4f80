"""Fixed-step integrators with the python-control argument order ``(f, t, x, u, dt, params)``."""

from __future__ import annotations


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
