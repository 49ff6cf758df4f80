"""Model-free adaptive fuzzy logic control (MFAFLC), eqs. (14)-(31) of the paper.

Per loop (front, rear), ``y`` the body corner velocity [m/s], ``e = y* - y``:

* ESO: ``F_hat`` of the ultra-local model ``y' = F + alpha u`` (see `eso`).
* iPI (12): ``u_iPI = (kp e + ki int(e) + y*' - F_hat) / alpha``.
* Fractional sliding surface (19), read with ``sig(e)^a = |e|^a sgn(e)``:

      s = e + k D^(lambda-1) sig(e)^a,   s' = e' + k D^lambda sig(e)^a,  1 < lambda < 2,

  both derivatives by one short-memory Grunwald-Letnikov operator (`fractional`),
  its history prefilled with the first sample, on ``sig(e)^a`` passed through an
  optional first-order low-pass (``fo_filter_hz``: a band-limited fractional
  differentiator; without it ``k D^lambda`` feeds the 1 kHz loop and k > ~0.5
  chatters, docs/controllers.md section 5.2).
* Fuzzy compensator (20)-(22): ``f_hat = theta^T xi(x)``, ``x = (int(e), e)``,
  approximating the ESO error as it enters the error equation.
* External control (29): ``alpha u_e = kp e + ki int(e) - f_hat - k D^lambda sig(e)^a
  - eta1 s - eta2 sat(s / phi)`` (a boundary layer of width phi replaces sgn(s)).
* Total (14), read as a force: ``u = u_iPI - u_e``.
* Adaptive law (31): ``theta' = gamma s xi(x)``, with projection onto
  ``|theta_l| <= theta_max``, optional leakage ``-sigma theta``, and adaptation
  frozen where the force is saturated in the direction that s asks for.

Sign convention: with ``e = y* - y`` and ``y' = F + alpha u`` the error equation
of ``u_iPI - u_e`` is ``e' + kp e + ki int(e) = delta + alpha u_e`` with
``delta = F_hat - F``: the paper's (15) with its ESO error read as
``F_hat - F``.  Then (29) gives ``s' = delta - f_hat - eta1 s - eta2 sat(s/phi)``
and (30)-(32) hold as printed.  ``kp e + ki int(e)`` cancels between (12) and
(29): the closed loop is set by the surface, not by kp and ki (docs/controllers.md).

Anti-windup: the ESO is fed the saturated force; the integral of the error is
clamped (`pid.clamp_integrate`); adaptation is frozen while saturated.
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
    kp, ki : float
        iPI gains [1/s], [1/s^2] of (12).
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
    theta_max, leakage : float
        Projection bound on each consequent [m/s^2] and sigma-leakage [1/s].
    int_range, err_range, sigma_ratio : float
        Fuzzy universes: outermost centres of int(e) [m] and e [m/s]; width / spacing.
    memory : float
        GL window [s] (``round(memory / dt)`` samples, dt of the first update).
    force_limit : float
        |u| limit [N].
    travel_protection : pid.TravelReference or None
    fo_filter_hz : float
        Corner frequency [Hz] of the low-pass on ``sig(e)^a`` before the GL
        operator; 0 disables it.
    """

    def __init__(self, kp, ki, alpha, eso_bandwidth, lam, k, a, eta1, eta2, phi, gamma,
                 theta_max, leakage, int_range, err_range, sigma_ratio, memory,
                 force_limit=2500.0, travel_protection=None, fo_filter_hz=0.0):
        if not 1.0 < lam < 2.0:
            raise ValueError(f'lambda = {lam!r}: expected 1 < lambda < 2 (eq. 19)')
        self.kp, self.ki, self.alpha = float(kp), float(ki), float(alpha)
        self.lam, self.k, self.a = float(lam), float(k), float(a)
        self.eta1, self.eta2, self.phi = float(eta1), float(eta2), float(phi)
        self.gamma, self.theta_max, self.leakage = float(gamma), float(theta_max), float(leakage)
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
        """Zero the integral, ESO, GL history, consequents and last command."""
        if self.eso is not None:
            self.eso.reset()
            self.gl.reset()
        self.integral = None
        self.theta = None
        self.u = None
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
            self._gdt = self.gamma * dt
            self._lp = (1.0 - np.exp(-2.0 * np.pi * self.fo_filter_hz * dt)
                        if self.fo_filter_hz > 0.0 else 1.0)
            self._sig_f = None
            self._leak = 1.0 - self.leakage * dt
            self.u = None
        if self.u is None:
            self.u = np.zeros_like(y)
            self.integral = np.zeros_like(y)
            self.theta = np.zeros((5, 5) + y.shape)
        F_hat = self.eso.update(y, self.u)        # a view, valid for this step
        e = -y
        v = -F_hat
        if self.travel is not None:
            ref = self.travel(meas)
            if ref is not None:
                e = e + ref[0]
                v += ref[1]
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
        # fuzzy compensator (20)-(22) on x = (int e, e)
        xi = self.fuzzy.basis(self.integral, e)
        theta = self.theta
        f_hat = (theta * xi).sum(axis=(0, 1))
        # (12) - (29): kp e + ki int(e) cancel, leaving the surface's reaching law
        sat = s * self._inv_phi
        np.minimum(sat, 1.0, out=sat)
        np.maximum(sat, -1.0, out=sat)
        v += f_hat
        v += self.k * d[1]
        v += self.eta1 * s
        v += self.eta2 * sat
        u = v * self._inv_alpha
        lim = self.force_limit
        gs = self._gdt * s
        if max(u.max(), -u.min()) > lim:
            # clamp the integral of e (fuzzy input x1) and freeze the adaptive law
            # where the force is saturated in the direction s asks for (u grows with s)
            out = np.abs(u) > lim
            self.integral = np.where(out & (e * u > 0.0), self.integral, self.integral + e * dt)
            gs = np.where(out & (s * u > 0.0), 0.0, gs)
            u = np.minimum(np.maximum(u, -lim), lim)
        else:
            self.integral = self.integral + e * dt
        # adaptive law (31) with leakage, projected onto |theta_l| <= theta_max
        if self._leak != 1.0:
            theta *= self._leak
        theta += gs * xi
        np.minimum(theta, self.theta_max, out=theta)
        np.maximum(theta, -self.theta_max, out=theta)
        self.u, self.s, self.f_hat = u, s, f_hat
        return u
