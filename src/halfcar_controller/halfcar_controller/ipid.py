"""Intelligent PI(D) of model-free control (Fliess and Join), eqs. (11)-(13).

Ultra-local model per loop: ``y' = F + alpha u`` (nu = 1), ``y`` the body corner
velocity [m/s]; ``F`` (everything the model does not know: the suspension,
the road, the other corner, the error of ``alpha``) is estimated by a linear
ESO fed the force actually applied.  The intelligent controller (12)

    u = (kp e + ki int(e) + kd e' + y*' - F_hat) / alpha,   e = y* - y

cancels the estimate and imposes ``e' + kp e + ki int(e) = -(F - F_hat)``
(13).  ``kd`` (0 in the paper's iPI) adds the derivative of the iPID form.

Anti-windup: the ESO sees the saturated force, so its estimate absorbs the
saturation (no hidden integrator winds up); the explicit integral of the
error is clamped as in `pid.clamp_integrate`.
"""

from __future__ import annotations

import numpy as np

from halfcar_plant.jit import kernel

from halfcar_controller.base import KernelController
from halfcar_controller.eso import LinearESO, eso_step
from halfcar_controller.pid import travel_params, travel_values


@kernel(nrt=False)
def ipid_step(p, s, m, dt, u):
    """One iPI(D) update (module docstring) for one vehicle.

    p = [kp, ki, kd, 1/alpha, force_limit, travel on, start, rate, ESO matrix (10)];
    s = [initialised, u1, u2, integral1, integral2, ESO state (10)].
    """
    kp, ki, kd, inv_a, lim = p[0], p[1], p[2], p[3], p[4]
    first = s[0] == 0.0
    if first:
        s[0] = 1.0
        for i in range(1, 5):
            s[i] = 0.0
    z = s[5:15]
    eso_step(p[8:18], z, m[2], m[3], s[1], s[2], first)
    moved, r0, r1, r2, r3 = travel_values(p[5], p[6], p[7], m)
    for i in range(2):
        e = -m[2 + i]
        v = -z[2 + i]
        if kd != 0.0:
            v -= kd * m[4 + i]
        if moved:
            e = e + (r0 if i == 0 else r1)
            v += (1.0 + kd) * (r2 if i == 0 else r3)
        integral = s[3 + i] + e * dt
        w = (kp * e + ki * integral + v) * inv_a
        if abs(w) > lim:
            if e * w > 0.0:   # conditional integration: hold the integral
                integral = s[3 + i]
                w = (kp * e + ki * integral + v) * inv_a
            w = min(max(w, -lim), lim)
        s[3 + i] = integral
        s[1 + i] = w
        u[i] = w


class IPIDController(KernelController):
    """Model-free iPI(D) with a linear ESO; see the module docstring.

    Parameters
    ----------
    kp, ki, kd : float
        Error dynamics gains [1/s], [1/s^2], [-].
    alpha : float
        Input gain of the ultra-local model [m/s^2 per N].
    eso_bandwidth : float
        ESO bandwidth w0 [rad/s].
    force_limit : float
        |u| limit [N].
    travel_protection : pid.TravelReference or None
    """

    KIND = 2
    step = staticmethod(ipid_step)

    def __init__(self, kp, ki, kd, alpha, eso_bandwidth, force_limit=2500.0,
                 travel_protection=None):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.alpha = float(alpha)
        self.eso_bandwidth = float(eso_bandwidth)
        self.force_limit = float(force_limit)
        self.travel = travel_protection
        self.eso = None
        self._S = None
        self.reset()

    def params(self, dt: float) -> np.ndarray:
        """The kernel's parameter vector (see `ipid_step`); the ESO discretised for `dt`."""
        self.eso = LinearESO(self.alpha, self.eso_bandwidth, dt)
        return np.concatenate([[self.kp, self.ki, self.kd, 1.0 / self.alpha, self.force_limit],
                               travel_params(self.travel), self.eso._c.reshape(-1)])

    def state_size(self, dt: float) -> int:
        """Length of the state vector (see `ipid_step`)."""
        return 15

    def _views(self) -> None:
        self.u = self._pair(1)
        self.integral = self._pair(3)
        self.eso.y_hat = self._pair(5)
        self.eso.F_hat = self._pair(7)

    def reset(self) -> None:
        """Zero the integral, the ESO and the last command."""
        super().reset()
        if self._S is None:
            self.integral = None
            self.u = None
