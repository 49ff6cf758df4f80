"""The road under each wheel, estimated from the ECU's signals, and the rear wheel's preview.

A steady-state Kalman filter on the linear half-car (`linear_model`) with the two road
heights as two more states, each the ISO 8608 shaping filter of SPEC section 8,

    z0' = -eps z0 + w,   eps = 2 pi n00 V,   E[w w] = (2 pi n0)^2 Gq(n0) V delta,

(n00 = 0.011 cycle/m, n0 = 0.1 cycle/m, Gq of the class), measured through
`linear_model.SENSORS` only (corner velocities and accelerations, deflections and their
rates: no height of anything).  The accelerations at t_k carry the force of the step
before (the plant publishes its outputs before it takes u_k), so the filter is told
u_{k-1} for them.  The front road estimate goes into a ring buffer: the rear wheel meets,
wheelbase / V later, the road the front wheel met (`FrontRoadPreview`).
Derivation and choices: docs/controllers.md, "Preview MPC".
"""

from __future__ import annotations

import functools
import math

import numpy as np

from halfcar_controller import linear_model as lm

N00, N0 = 0.011, 0.1
"""ISO 8608 shaping-filter frequencies [cycle/m] (SPEC section 8)."""


@functools.lru_cache(maxsize=16)
def road_filter(dt: float, speed: float, gq: float, sensor_sigma: tuple):
    """``(Ad, Bd, C, Du, L)`` of the filter at sample time `dt` [s] (cached: pure).

    Ad (10, 10), Bd (10, 2) the ZOH model of [x; z01; z02] with the forces as inputs;
    C (8, 10), Du (8, 2) the sensors; L (10, 8) the steady-state Kalman gain for road
    class `gq` [m^3] at `speed` [m/s] and sensor noise `sensor_sigma` (8,) [SI].
    """
    from scipy.linalg import expm, solve_discrete_are

    A, B, C, D = lm.linear_halfcar().select()
    eps = 2.0 * math.pi * N00 * speed
    Aa = np.zeros((10, 10))
    Aa[:8, :8], Aa[:8, 8:] = A, B[:, list(lm.ROAD)]
    Aa[8, 8] = Aa[9, 9] = -eps
    Ba = np.zeros((10, 2))
    Ba[:8] = B[:, list(lm.FORCE)]
    # ZOH of [A B; 0 0] (the force held over a step)
    big = np.zeros((12, 12))
    big[:10, :10], big[:10, 10:] = Aa * dt, Ba * dt
    e = expm(big)
    Ad, Bd = e[:10, :10], e[:10, 10:]
    rows = list(lm.SENSORS)
    Cs = np.hstack([C[rows], D[np.ix_(rows, list(lm.ROAD))]])
    Du = D[np.ix_(rows, list(lm.FORCE))]
    q = (2.0 * math.pi * N0) ** 2 * gq * speed            # white road-rate intensity [m^2/s]
    Qd = np.zeros((10, 10))
    # the discrete process noise of the road states: integral of e^{-eps t} q e^{-eps t}
    Qd[8, 8] = Qd[9, 9] = q * (1.0 - math.exp(-2.0 * eps * dt)) / (2.0 * eps)
    R = np.diag(np.asarray(sensor_sigma, dtype=float) ** 2)
    P = solve_discrete_are(Ad.T, Cs.T, Qd + 1e-18 * np.eye(10), R)
    L = P @ Cs.T @ np.linalg.inv(Cs @ P @ Cs.T + R)
    return Ad, Bd, Cs, Du, L


class RoadEstimator:
    """The filter of the module docstring, one sample at a time.

    ``update(m, u_prev)`` takes the flat measurement (`base.MEASUREMENT_SIZE`) at t_k
    and the force applied over the step before, and returns the estimate at t_k of
    [x (8); z01; z02]; ``predict(u)`` then advances it with the force of step k.
    """

    def __init__(self, dt, speed, gq, sensor_sigma):
        self.Ad, self.Bd, self.C, self.Du, self.L = road_filter(
            float(dt), float(speed), float(gq), tuple(float(s) for s in sensor_sigma))
        self.xi = np.zeros(10)

    def update(self, m, u_prev) -> np.ndarray:
        """The estimate at t_k from the sensors of `m` (m[2:10] = `linear_model.SENSORS`)."""
        y = m[2:10]
        self.xi = self.xi + self.L @ (y - self.C @ self.xi - self.Du @ u_prev)
        return self.xi

    def predict(self, u) -> None:
        """Advance the estimate to t_k+1 under the force `u` held over the step."""
        self.xi = self.Ad @ self.xi + self.Bd @ u


class FrontRoadPreview:
    """The rear wheel's road over a horizon, from the front wheel's past estimates.

    The rear wheel at time t is on the road the front wheel was on at t - wheelbase / V.
    `push` stores the front estimate of each plant step; `rear(steps)` returns the rear
    road at the given future steps (plant steps from now): from the buffer where that
    road has been under the front wheel already (linear interpolation between samples),
    else the newest front estimate held.  Before the first sample the road is flat (0).
    """

    def __init__(self, dt: float, speed: float, wheelbase: float):
        self.lag = wheelbase / speed / dt          # the delay in plant steps
        self.size = int(math.ceil(self.lag)) + 2
        self.buf = np.zeros(self.size)
        self.k = -1

    def push(self, z01: float) -> None:
        """Store the front road estimate of the next plant step."""
        self.k += 1
        self.buf[self.k % self.size] = z01

    def rear(self, steps: np.ndarray) -> np.ndarray:
        """The rear road [m] at plant steps ``k + steps`` (k the newest sample)."""
        back = self.lag - np.asarray(steps, dtype=float)    # steps before now, front wheel
        back = np.maximum(back, 0.0)
        i0 = np.floor(back).astype(int)
        frac = back - i0
        newer = self._at(self.k - i0)
        older = self._at(self.k - i0 - 1)
        return newer + frac * (older - newer)

    def _at(self, k: np.ndarray) -> np.ndarray:
        k = np.asarray(k)
        return np.where(k >= 0, self.buf[np.mod(k, self.size)], 0.0)
