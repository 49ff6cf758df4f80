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

from halfcar_plant.jit import kernel

from halfcar_controller.base import KernelController, pack_measurement
from halfcar_plant.rundata import Measurement


def clamp_integrate(integral, e, dt, u_raw, limit):
    """One clamped integration step: ``integral + e dt`` except where it would wind up.

    Where ``|u_raw| > limit`` and ``e`` has the sign of ``u_raw`` the old value is kept.
    Returns the new integral (a new array).
    """
    winding = (np.abs(u_raw) > limit) & (e * u_raw > 0.0)
    return np.where(winding, integral, integral + e * dt)


@kernel(nrt=False)
def travel_values(on, start, rate, m):
    """`travel_reference` as floats ``(active, y1*, y2*, y1*', y2*')`` (no array)."""
    if on == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0
    d0, d1 = m[6], m[7]
    if max(d0, d1) <= start and min(d0, d1) >= -start:   # inside the free travel
        return False, 0.0, 0.0, 0.0, 0.0
    excess0 = max(d0 - start, 0.0) + min(d0 + start, 0.0)
    excess1 = max(d1 - start, 0.0) + min(d1 + start, 0.0)
    r0 = m[8] if excess0 != 0.0 else 0.0
    r1 = m[9] if excess1 != 0.0 else 0.0
    return True, -rate * excess0, -rate * excess1, -rate * r0, -rate * r1


@kernel(nrt=False)
def travel_reference(on, start, rate, m, ref):
    """Travel-protection reference into `ref` = (y1*, y2*, y1*', y2*'); False when inactive.

    `on` 0 disables it; `m` is the flat measurement (deflections m[6:8],
    their rates m[8:10]).  See `TravelReference`.
    """
    moved, a, b, c, d = travel_values(on, start, rate, m)
    if moved:
        ref[0] = a
        ref[1] = b
        ref[2] = c
        ref[3] = d
    return moved


class TravelReference:
    """Velocity reference that keeps the suspension inside its travel (beyond the paper).

    Inside ``|d| <= start`` the reference is zero (the paper's y* = 0).  Beyond
    it the body corner is asked to follow its wheel:

        y* = -rate * (d - start * sgn d),   y*' = -rate * d'   (for |d| > start)

    where ``d`` is the suspension deflection [m] (positive in extension) and
    ``rate`` [1/s] sets how fast the excess is taken back.  This changes only
    the reference of the model-free loop, so the ESO-based controllers do not
    see it as a disturbance to cancel.  The law is the kernel `travel_reference`.
    """

    def __init__(self, start: float, rate: float):
        self.start = float(start)
        self.rate = float(rate)

    def __call__(self, meas: Measurement):
        """``(y*, y*')`` [m/s, m/s^2] for the sample `meas`, or None when both are zero."""
        ref = np.zeros(4)
        if not travel_reference(1.0, self.start, self.rate, pack_measurement(meas), ref):
            return None
        return ref[:2], ref[2:]


def travel_params(travel) -> list:
    """``[on, start, rate]`` of a `TravelReference` or None, for a kernel parameter vector."""
    return [0.0, 0.0, 0.0] if travel is None else [1.0, travel.start, travel.rate]


@kernel(nrt=False)
def pid_step(p, s, m, dt, u):
    """One PID update (module docstring) for one vehicle.

    p = [kp/alpha, ki/alpha, kd/alpha, force_limit, travel on, start, rate];
    s = [initialised, u1, u2, integral1, integral2].
    """
    cp, ci, cd, lim = p[0], p[1], p[2], p[3]
    if s[0] == 0.0:
        s[0] = 1.0
        s[3] = 0.0
        s[4] = 0.0
    moved, r0, r1, r2, r3 = travel_values(p[4], p[5], p[6], m)
    for i in range(2):
        e = -m[2 + i]
        de = -m[4 + i]
        if moved:
            e = e + (r0 if i == 0 else r1)
            de = de + (r2 if i == 0 else r3)
        v = cp * e + ci * (s[3 + i] + e * dt) + cd * de
        integral = s[3 + i] + e * dt
        if abs(v) > lim:
            if e * v > 0.0:   # conditional integration: hold the integral
                integral = s[3 + i]
                v = cp * e + ci * integral + cd * de
            v = min(max(v, -lim), lim)
        s[3 + i] = integral
        s[1 + i] = v
        u[i] = v


class PIDController(KernelController):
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

    KIND = 1
    step = staticmethod(pid_step)
    reset_on_new_dt = False

    def __init__(self, kp, ki, kd, alpha, force_limit=2500.0, travel_protection=None):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.alpha = float(alpha)
        self.force_limit = float(force_limit)
        self.travel = travel_protection
        a = self.alpha
        self._cp, self._ci, self._cd = self.kp / a, self.ki / a, self.kd / a
        self._S = None
        self.reset()

    def params(self, dt: float) -> np.ndarray:
        """The kernel's parameter vector (see `pid_step`)."""
        return np.array([self._cp, self._ci, self._cd, self.force_limit,
                         *travel_params(self.travel)])

    def state_size(self, dt: float) -> int:
        """Length of the state vector (see `pid_step`)."""
        return 5

    def _views(self) -> None:
        self.u = self._pair(1)
        self.integral = self._pair(3)

    def reset(self) -> None:
        """Zero the integral and the last command."""
        super().reset()
        if self._S is None:
            self.integral = None
            self.u = None
