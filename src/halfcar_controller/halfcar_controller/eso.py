"""Linear extended state observer (ESO) of the ultra-local model y' = F + alpha u.

The ultra-local model of model-free control (eq. 11 with nu = 1) treats the
unknown dynamics ``F`` as an extra state with zero derivative.  The observer

    y_hat' = F_hat + alpha u + beta1 (y - y_hat)
    F_hat' =                   beta2 (y - y_hat),     beta1 = 2 w0, beta2 = w0^2

places both observer poles at ``-w0`` (bandwidth parametrisation, Gao 2003):
the estimate follows the true ``F`` through ``F_hat / F = w0^2 / (s + w0)^2``.

It is discretised exactly for a zero-order hold on ``u`` (the plant holds
the force over a step) and a first-order hold on ``y`` (linear between
samples), by one matrix exponential computed once: exact at any ``w0 dt`` for
a measurement that ramps over the step (a held ``y_k`` would leave a bias
of ``y' (w0 dt)^2 / 12`` even with the mean of the step).
At step k the observer is advanced from t_{k-1} to t_k with the force
actually applied over that step (the saturated ``u_{k-1}``) and the samples
``y_{k-1}``, ``y_k``, then read: ``F_hat_k`` already uses ``y_k`` (a current
estimator), one sample less delay in the loop.
"""

from __future__ import annotations

import functools

import numpy as np

from halfcar_plant.jit import kernel


def expm_small(a: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small square matrix (scaling and squaring, Taylor 20)."""
    a = np.asarray(a, dtype=float)
    norm = np.abs(a).sum(axis=1).max()
    k = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    b = a / 2.0 ** k
    term = np.eye(len(a))
    out = term.copy()
    for n in range(1, 21):
        term = term @ b / n
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


@functools.lru_cache(maxsize=32)
def _transition(alpha: float, bandwidth: float, dt: float) -> np.ndarray:
    """exp(aug dt) of the observer's augmented system (read-only; `LinearESO` copies it).

    z' = A z + Bu u + By y, z = [y_hat, F_hat]; u held (ZOH), y linear between
    samples (first-order hold): augmented state [z, u, y, y'] with u' = 0, (y)' = y',
    (y')' = 0, one matrix exponential, computed once per (alpha, w0, dt): a study
    builds many observers alike.
    """
    b1, b2 = 2.0 * bandwidth, bandwidth ** 2
    aug = np.zeros((5, 5))
    aug[:2, :2] = [[-b1, 1.0], [-b2, 0.0]]
    aug[:2, 2] = [alpha, 0.0]
    aug[:2, 3] = [b1, b2]
    aug[3, 4] = 1.0
    e = expm_small(aug * dt)
    e.setflags(write=False)
    return e


class LinearESO:
    """Second-order linear ESO for ``y' = F + alpha u``, one per loop, batched.

    Parameters
    ----------
    alpha : float
        Assumed input gain of the ultra-local model [m/s^2 per N].
    bandwidth : float
        Observer bandwidth w0 [rad/s] (both poles at -w0).
    dt : float
        Sample time [s].

    Attributes
    ----------
    y_hat, F_hat : arrays of the measurement's shape, after the first update
        Estimates of y [m/s] and F [m/s^2].
    """

    def __init__(self, alpha: float, bandwidth: float, dt: float):
        self.alpha = float(alpha)
        self.bandwidth = float(bandwidth)
        self.dt = float(dt)
        e = _transition(self.alpha, self.bandwidth, self.dt).copy()
        self.ad = e[:2, :2]
        eu, ey, es = e[:2, 2], e[:2, 3], e[:2, 4] / self.dt
        # z_k = ad z_{k-1} + eu u_{k-1} + (ey - es) y_{k-1} + es y_k
        self.bd = np.stack([eu, ey - es, es], axis=1)
        self._c = np.concatenate([self.ad, self.bd], axis=1)   # (2, 5) on [z, u, y_{k-1}, y_k]
        self.y_hat = None
        self.F_hat = None
        self._z = None

    def reset(self) -> None:
        """Forget the estimates; the next update starts from y_hat = y, F_hat = 0."""
        self.y_hat = None
        self.F_hat = None
        self._z = None

    def update(self, y, u_applied):
        """Advance one step with the applied force `u_applied` and measurement `y`; return F_hat.

        On the first call (after construction or `reset`) the observer is
        initialised to ``y_hat = y``, ``F_hat = 0`` and not advanced.  `y` is
        (2,) or (2, N); each vehicle is advanced by the kernel `eso_step`.
        """
        y = np.asarray(y, dtype=float)
        cols = y.reshape(2, -1)
        u = np.broadcast_to(np.asarray(u_applied, dtype=float).reshape(2, -1), cols.shape)
        first = self._z is None
        if first:
            self._z = np.zeros((cols.shape[1], 10))
            self._cflat = np.ascontiguousarray(self._c.reshape(-1))
        z = self._z
        for j in range(cols.shape[1]):
            eso_step(self._cflat, z[j], cols[0, j], cols[1, j], u[0, j], u[1, j], first)
        self.y_hat = z[:, 0:2].T.reshape(y.shape)
        self.F_hat = z[:, 2:4].T.reshape(y.shape)
        return self.F_hat


@kernel(nrt=False)
def eso_step(c, z, y0, y1, u0, u1, first):
    """`LinearESO.update` of both loops for one vehicle, on the flat state `z` (10,).

    `z` holds the rows y_hat, F_hat, u_{k-1}, y_{k-1}, y_k, each a pair
    ``z[2 r], z[2 r + 1]``; `c` is the (2, 5) matrix `LinearESO._c` flattened.
    `first`: initialise to y_hat = y, F_hat = 0 without advancing.
    """
    if first:
        for r in range(5):
            z[2 * r] = 0.0
            z[2 * r + 1] = 0.0
        z[0], z[1] = y0, y1
        z[8], z[9] = y0, y1
        return
    z[6], z[7] = z[8], z[9]
    z[8], z[9] = y0, y1
    z[4], z[5] = u0, u1
    for i in range(2):
        a = 0.0
        b = 0.0
        for r in range(5):
            a += c[r] * z[2 * r + i]
            b += c[5 + r] * z[2 * r + i]
        z[i] = a
        z[2 + i] = b
