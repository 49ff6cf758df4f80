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

from .base import Measurement
from .eso import LinearESO


class IPIDController:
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

    def __init__(self, kp, ki, kd, alpha, eso_bandwidth, force_limit=2500.0,
                 travel_protection=None):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.alpha = float(alpha)
        self.eso_bandwidth = float(eso_bandwidth)
        self.force_limit = float(force_limit)
        self.travel = travel_protection
        self.eso = None
        self.reset()

    def reset(self) -> None:
        """Zero the integral, the ESO and the last command."""
        if self.eso is not None:
            self.eso.reset()
        self.integral = None
        self.u = None

    def update(self, t, meas: Measurement, dt) -> np.ndarray:
        """Saturated force [N], shape of ``meas.corner_vel``."""
        y = np.asarray(meas.corner_vel, dtype=float)
        if self.eso is None or self.eso.dt != dt:  # discretise for the caller's step
            self.eso = LinearESO(self.alpha, self.eso_bandwidth, dt)
            self.u = None
        if self.u is None:
            self.u = np.zeros_like(y)
            self.integral = np.zeros_like(y)
        F_hat = self.eso.update(y, self.u)
        e = -y
        v = -F_hat
        if self.kd != 0.0:
            v -= self.kd * np.asarray(meas.corner_acc, dtype=float)
        if self.travel is not None:
            ref = self.travel(meas)
            if ref is not None:
                e = e + ref[0]
                v += (1.0 + self.kd) * ref[1]   # y*' of (12), and kd y*' of kd e'
        lim = self.force_limit
        inv_a = 1.0 / self.alpha
        integral = self.integral + e * dt
        u = (self.kp * e + self.ki * integral + v) * inv_a
        if max(u.max(), -u.min()) > lim:
            winding = (np.abs(u) > lim) & (e * u > 0.0)
            if winding.any():
                integral = np.where(winding, self.integral, integral)
                u = (self.kp * e + self.ki * integral + v) * inv_a
            u = np.minimum(np.maximum(u, -lim), lim)
        self.integral = integral
        self.u = u
        return u
