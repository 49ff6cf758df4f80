"""Model-free adaptive fuzzy logic control (MFAFLC), eqs. (14)-(31) of the paper.

Per loop (front, rear), ``y`` the body corner velocity [m/s], ``e = y* - y``:

* ESO: ``F_hat`` of the ultra-local model ``y' = F + alpha u`` (see `eso`), fed the
  applied force *without* the fuzzy compensator's share (below).
* Fractional sliding surface (19), read with ``sig(e)^a = |e|^a sgn(e)``:

      s = e + k D^(lambda-1) sig(e)^a,   s' = e' + k D^lambda sig(e)^a,  1 < lambda < 2,

  both derivatives by one short-memory Grunwald-Letnikov operator (`fractional`),
  its history prefilled with the first sample, on ``sig(e)^a`` passed through an
  optional first-order low-pass (``fo_filter_hz``, docs/controllers.md section 5.2).
* Base law, (12) - (29) with ``kp e + ki int(e)`` cancelled (they cancel exactly, so
  they are not parameters): ``alpha u_b = y*' - F_hat + k D^lambda sig(e)^a + eta1 s
  + eta2 sat(s / phi)``.
* Fuzzy compensator (20)-(22) on ``x = (x1, x2)``, ``x1`` the washed-out integral of e
  (``x1' = e - w x1``), ``x2 = e``, with the odd regressor ``psi(x) = xi(x) - xi(-x)``
  (so ``f_hat(0) = 0``): ``f_hat = theta^T psi(x)``, ``u_f = f_hat / alpha``.
* Total: ``u = u_b + u_f``, saturated.  The ESO integrates ``u - u_f``: kept out of
  the observer's input, the compensator acts on the corner with the true gain b0
  instead of being integrated (and mostly cancelled) by the ESO loop
  (docs/controllers.md section 5.5).
* Adaptive law (31) with e-modification and projection:
  ``theta' = gamma s psi(x) - nu |s| theta``, ``|theta_l| <= theta_max``, frozen where
  the force is saturated in the direction that s asks for.

Anti-windup: the ESO is fed the saturated force (minus the fuzzy share); x1 is a
washed-out integral (bounded by |e|max / w); adaptation is frozen while saturated.
"""

from __future__ import annotations

import numpy as np

from .base import Measurement
from .eso import LinearESO
from .fractional import ShortMemoryGL
from .fuzzy import FuzzyBasis, gaussian_sets


class MFAFLCController:
    """ESO + iPI + adaptive fuzzy fractional-order compensator.

    Parameters
    ----------
    alpha : float
        Input gain of the ultra-local model [m/s^2 per N].
    eso_bandwidth : float
        ESO bandwidth [rad/s].
    lam, k, a : float
        Surface (19): order lambda in (1, 2), gain k [s^(lambda-1) (m/s)^(1-a)], exponent a > 0.
    eta1, eta2, phi : float
        Reaching law: linear gain [1/s], robust gain [m/s^2], boundary layer [m/s].
    gamma : float
        Adaptation gain of (31) [1/s^2: (m/s^2 of f_hat) per (m/s of s) per s].
    theta_max : float
        Projection bound on each consequent [m/s^2].
    e_mod : float
        e-modification nu [1/m]: theta decays at the rate nu |s| while s is large.
    int_range, err_range, sigma_ratio : float
        Fuzzy universes: outermost centres of x1 [m] and e [m/s]; width / spacing.
    memory : float
        GL window [s] (``round(memory / dt)`` samples, dt of the first update).
    force_limit : float
        |u| limit [N].
    travel_protection : pid.TravelReference or None
    fo_filter_hz : float
        Corner frequency [Hz] of the low-pass on ``sig(e)^a`` before the GL
        operator; 0 disables it.
    washout : float
        Washout rate w [1/s] of the fuzzy input x1 (``x1' = e - w x1``).
    """

    def __init__(self, alpha, eso_bandwidth, lam, k, a, eta1, eta2, phi, gamma, theta_max,
                 e_mod, int_range, err_range, sigma_ratio, memory, force_limit=2500.0,
                 travel_protection=None, fo_filter_hz=0.0, washout=2.0):
        if not 1.0 < lam < 2.0:
            raise ValueError(f'lambda = {lam!r}: expected 1 < lambda < 2 (eq. 19)')
        self.alpha = float(alpha)
        self.lam, self.k, self.a = float(lam), float(k), float(a)
        self.eta1, self.eta2, self.phi = float(eta1), float(eta2), float(phi)
        self.gamma, self.theta_max, self.e_mod = float(gamma), float(theta_max), float(e_mod)
        self.washout = float(washout)
        self.force_limit = float(force_limit)
        self.travel = travel_protection
        self.eso_bandwidth, self.memory = float(eso_bandwidth), float(memory)
        self.eso = None
        self.gl = None
        c1, s1 = gaussian_sets(int_range, sigma_ratio)
        c2, s2 = gaussian_sets(err_range, sigma_ratio)
        self.fuzzy = FuzzyBasis(c1, s1, c2, s2)
        self._inv_phi = 1.0 / self.phi
        self.fo_filter_hz = float(fo_filter_hz)
        self._inv_alpha = 1.0 / self.alpha
        self.reset()

    def reset(self) -> None:
        """Zero x1, ESO, GL history, consequents and last command."""
        if self.eso is not None:
            self.eso.reset()
            self.gl.reset()
        self.x1 = None
        self.theta = None
        self.u = None
        self.u_f = None
        self.s = None
        self.f_hat = None
        self._sig_f = None

    def update(self, t, meas: Measurement, dt) -> np.ndarray:
        """Saturated force [N], shape of ``meas.corner_vel``."""
        y = np.asarray(meas.corner_vel, dtype=float)
        if self.eso is None or self.eso.dt != dt:  # discretise for the caller's step
            self.eso = LinearESO(self.alpha, self.eso_bandwidth, dt)
            self.gl = ShortMemoryGL((self.lam - 1.0, self.lam), dt,
                                    max(1, int(round(self.memory / dt))), prefill=True)
            self._lp = (1.0 - np.exp(-2.0 * np.pi * self.fo_filter_hz * dt)
                        if self.fo_filter_hz > 0.0 else 1.0)
            self._sig_f = None
            self.u = None
        if self.u is None:
            self.u = np.zeros_like(y)
            self.u_f = np.zeros_like(y)
            self.x1 = np.zeros_like(y)
            self.theta = np.zeros((5, 5) + y.shape)
        F_hat = self.eso.update(y, self.u - self.u_f)     # a view, valid for this step
        e = -y
        v = -F_hat
        if self.travel is not None:
            ref = self.travel(meas)
            if ref is not None:
                e = e + ref[0]
                v = v + ref[1]
        # fractional surface (19): s = e + k D^(lam-1) sig(e)^a; its rate needs D^lam
        sig = e if self.a == 1.0 else np.sign(e) * np.abs(e) ** self.a
        if self._lp != 1.0:   # band limit of the fractional differentiator
            if self._sig_f is None:
                self._sig_f = np.array(sig, dtype=float)
            else:
                self._sig_f += self._lp * (sig - self._sig_f)
            sig = self._sig_f
        d = self.gl.push(sig)
        s = e + self.k * d[0]
        # base law (12) - (29): the surface's reaching law through the ESO
        sat = s * self._inv_phi
        np.minimum(sat, 1.0, out=sat)
        np.maximum(sat, -1.0, out=sat)
        v += self.k * d[1]
        v += self.eta1 * s
        v += self.eta2 * sat
        # fuzzy compensator (20)-(22) on x = (washed-out int e, e), odd regressor
        psi = self.fuzzy.basis(self.x1, e)
        psi -= psi[::-1, ::-1].copy()       # xi(x) - xi(-x): the centres are symmetric
        f_hat = (self.theta * psi).sum(axis=(0, 1))
        u_f = f_hat * self._inv_alpha
        u = v * self._inv_alpha + u_f
        self.x1 = self.x1 + (e - self.washout * self.x1) * dt
        self.u = self._adapt(u, s, psi, dt)
        self.u_f, self.s, self.f_hat = u_f, s, f_hat
        return self.u

    def _adapt(self, u, s, psi, dt):
        """Adaptive law (31) on theta (in place); returns the saturated force.

        ``theta += dt (gamma s psi - nu |s| theta)``, then projection onto
        ``|theta_l| <= theta_max``; the gradient step is dropped where ``|u|`` is at
        the limit and ``s`` asks for more (``s u > 0``).
        """
        lim = self.force_limit
        gs = (self.gamma * dt) * s
        if max(u.max(), -u.min()) > lim:
            gs = np.where((np.abs(u) > lim) & (s * u > 0.0), 0.0, gs)
            u = np.minimum(np.maximum(u, -lim), lim)
        theta = self.theta
        if self.e_mod != 0.0:
            theta *= 1.0 - (self.e_mod * dt) * np.abs(s)
        theta += gs * psi
        np.minimum(theta, self.theta_max, out=theta)
        np.maximum(theta, -self.theta_max, out=theta)
        return u
