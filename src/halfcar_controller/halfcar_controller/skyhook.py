"""Skyhook, groundhook and their hybrid, active or semi-active (Karnopp's dampers).

Per corner i (front, rear), from the measured signals only (SPEC section 2): the body
corner velocity ``y_i`` (``body/corners`` velocity), the deflection rate ``d_i'``
(``suspension/deflection`` velocity) and so the wheel velocity ``w_i = y_i - d_i'``:

    active:       u* = -c_sky y_i + c_gnd w_i

``u`` pushes the body up and the wheel down, so ``-c_sky y`` is a damper from the body to
the sky (the inertial frame) and ``+c_gnd w`` one from the wheel to the ground.  Skyhook
is ``c_gnd = 0``, groundhook ``c_sky = 0``, the hybrid both.

Semi-active: a controllable damper in parallel with the passive one, whose coefficient
``c_v`` the ECU sets within ``[c_min, c_max]``; its force is ``u = -c_v d'``, so
``u d' = -c_v d'^2 <= 0`` (it only dissipates).  The clipped law (continuous skyhook):

    c_v = clip(-u* / d', c_min, c_max)   where u* d' < 0 (the damper can give u*'s sign),
    c_v = c_min                          elsewhere (it would have to push: not possible).

Both are saturated to ``|u| <= force_limit`` (which keeps the sign, so still dissipative).
"""

from __future__ import annotations

import numpy as np

from halfcar_plant.jit import kernel

from halfcar_controller.base import KernelController


@kernel(nrt=False)
def semi_active_force(demand, rate, c_min, c_max):
    """Force [N] of a damper of coefficient in [c_min, c_max] closest to `demand` at the
    deflection rate `rate` [m/s] (module docstring); 0 at rate 0."""
    if rate == 0.0:
        return 0.0
    c = -demand / rate
    c = min(max(c, c_min), c_max)   # c < 0 (demand would push) clips to c_min
    return -c * rate


@kernel(nrt=False)
def sky_step(p, s, m, dt, u):
    """One skyhook / groundhook / hybrid update (module docstring) for one vehicle.

    p = [c_sky, c_gnd, semi-active (0/1), c_min, c_max, force_limit]; s = [initialised, u1, u2].
    """
    c_sky, c_gnd, semi, c_min, c_max, lim = p[0], p[1], p[2], p[3], p[4], p[5]
    if s[0] == 0.0:
        s[0] = 1.0
    for i in range(2):
        y = m[2 + i]
        rate = m[8 + i]
        v = -c_sky * y + c_gnd * (y - rate)
        if semi != 0.0:
            v = semi_active_force(v, rate, c_min, c_max)
        v = min(max(v, -lim), lim)
        s[1 + i] = v
        u[i] = v


class SkyhookController(KernelController):
    """Skyhook / groundhook / hybrid, active or semi-active; see the module docstring.

    Parameters
    ----------
    sky_damping, ground_damping : float
        c_sky on the body corner velocity, c_gnd on the wheel velocity [N s/m].
    semi_active : bool
        True: the force a controllable damper in [damping_min, damping_max] can give.
    damping_min, damping_max : float
        Range of the controllable damper [N s/m] (semi-active only).
    force_limit : float
        |u| limit [N].
    """

    KIND = 5
    step = staticmethod(sky_step)
    reset_on_new_dt = False

    def __init__(self, sky_damping, ground_damping, semi_active=False, damping_min=0.0,
                 damping_max=3000.0, force_limit=2500.0):
        self.sky_damping, self.ground_damping = float(sky_damping), float(ground_damping)
        self.semi_active = bool(semi_active)
        self.damping_min, self.damping_max = float(damping_min), float(damping_max)
        self.force_limit = float(force_limit)
        self._S = None
        self.reset()

    def params(self, dt: float) -> np.ndarray:
        """The kernel's parameter vector (see `sky_step`)."""
        return np.array([self.sky_damping, self.ground_damping, float(self.semi_active),
                         self.damping_min, self.damping_max, self.force_limit])

    def state_size(self, dt: float) -> int:
        """Length of the state vector (see `sky_step`)."""
        return 3

    def _views(self) -> None:
        self.u = self._pair(1)

    def reset(self) -> None:
        """Zero the last command."""
        super().reset()
        if self._S is None:
            self.u = None
