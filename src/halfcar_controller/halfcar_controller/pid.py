"""Classical PID on the body corner velocities, with clamping anti-windup.

Per loop (front, rear), with ``e = y* - y``, ``y`` the corner velocity [m/s]:

    u = (kp e + ki int(e) + kd e') / alpha,     saturated to |u| <= force_limit.

The gains are those printed in section 4 of the paper (kp 18.1409, ki 18.1413,
kd 0.0021) read in the units of the ultra-local model, i.e. divided by the
same ``alpha`` as the iPI of eq. (12) (SPEC section 8: this reading reproduces
the paper's PID result).  ``e'`` is taken from the measured corner
acceleration (``body/corners`` effort) rather than by differencing, so no
derivative filter is needed.

Anti-windup: conditional integration ("clamping"): the integral is not
advanced on a step where the unsaturated demand is beyond the limit and the
error would drive it further out.
"""

from __future__ import annotations

import numpy as np

from .base import Measurement


def clamp_integrate(integral, e, dt, u_raw, limit):
    """One clamped integration step: ``integral + e dt`` except where it would wind up.

    Where ``|u_raw| > limit`` and ``e`` has the sign of ``u_raw`` the old value is kept.
    Returns the new integral (a new array).
    """
    winding = (np.abs(u_raw) > limit) & (e * u_raw > 0.0)
    return np.where(winding, integral, integral + e * dt)


class TravelReference:
    """Velocity reference that keeps the suspension inside its travel (beyond the paper).

    Inside ``|d| <= start`` the reference is zero (the paper's y* = 0).  Beyond
    it the body corner is asked to follow its wheel:

        y* = -rate * (d - start * sgn d),   y*' = -rate * d'   (for |d| > start)

    where ``d`` is the suspension deflection [m] (positive in extension) and
    ``rate`` [1/s] sets how fast the excess is taken back.  This changes only
    the reference of the model-free loop, so the ESO-based controllers do not
    see it as a disturbance to cancel.
    """

    def __init__(self, start: float, rate: float):
        self.start = float(start)
        self.rate = float(rate)

    def __call__(self, meas: Measurement):
        """``(y*, y*')`` [m/s, m/s^2] for the sample `meas`, or None when both are zero."""
        d = np.asarray(meas.deflection, dtype=float)
        lim = self.start
        if d.max() <= lim and d.min() >= -lim:   # the usual case: inside the free travel
            return None
        excess = np.maximum(d - lim, 0.0) + np.minimum(d + lim, 0.0)
        rate = np.where(excess != 0.0, np.asarray(meas.deflection_rate, dtype=float), 0.0)
        return -self.rate * excess, -self.rate * rate


class PIDController:
    """PID of the corner velocities; see the module docstring for the law.

    Parameters
    ----------
    kp, ki, kd : float
        Gains of the error [1/s], its integral [1/s^2] and its rate [-], in
        the units of the ultra-local model (divided by `alpha` to give N).
    alpha : float
        Input gain [m/s^2 per N] that scales the gains to a force.
    force_limit : float
        |u| limit [N].
    travel_protection : TravelReference or None
        Beyond-the-paper travel protection (None: the paper's y* = 0).
    """

    def __init__(self, kp, ki, kd, alpha, force_limit=2500.0, travel_protection=None):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.alpha = float(alpha)
        self.force_limit = float(force_limit)
        self.travel = travel_protection
        a = self.alpha
        self._cp, self._ci, self._cd = self.kp / a, self.ki / a, self.kd / a
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the last command."""
        self.integral = None
        self.u = None

    def update(self, t, meas: Measurement, dt) -> np.ndarray:
        """Saturated force [N], shape of ``meas.corner_vel``."""
        e = -np.asarray(meas.corner_vel, dtype=float)
        de = -np.asarray(meas.corner_acc, dtype=float)
        if self.travel is not None:
            ref = self.travel(meas)
            if ref is not None:
                e = e + ref[0]
                de = de + ref[1]
        if self.integral is None:
            self.integral = np.zeros_like(e)
        lim = self.force_limit
        integral = self.integral + e * dt
        u = self._cp * e + self._ci * integral + self._cd * de
        if max(u.max(), -u.min()) > lim:
            winding = (np.abs(u) > lim) & (e * u > 0.0)
            if winding.any():
                integral = np.where(winding, self.integral, integral)
                u = self._cp * e + self._ci * integral + self._cd * de
            u = np.minimum(np.maximum(u, -lim), lim)
        self.integral = integral
        self.u = u
        return u
