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

from halfcar_plant.jit import kernel

from .base import KernelController
from .eso import LinearESO, eso_step
from .fractional import ShortMemoryGL, gl_push
from .fuzzy import FuzzyBasis, gaussian_sets, normalized_grades
from .pid import travel_params, travel_reference

P_FIXED = 43
"""Parameter vector: 43 scalars (see `mfaflc_step`), then the GL weights (2 L)."""
S_FIXED = 72
"""State vector: 72 scalars (see `mfaflc_step`), then the GL ring buffer (2 L x 2)."""


@kernel
def adaptive_law(theta, xi, gain, leak, theta_max):
    """Adaptive law (31) of one loop, in place: theta <- proj(leak theta + gain xi).

    `theta`, `xi` (25,): consequents and fuzzy basis; `gain` = gamma dt s,
    0 while adaptation is frozen (force saturated in the direction s asks
    for); `leak` = 1 - sigma dt; projection onto ``|theta_l| <= theta_max``.
    """
    for q in range(theta.shape[0]):
        th = theta[q]
        if leak != 1.0:
            th *= leak
        th += gain * xi[q]
        theta[q] = max(min(th, theta_max), -theta_max)


@kernel
def mfaflc_step(p, s, m, dt, u):
    """One MFAFLC update (module docstring) for one vehicle.

    p = [kp, ki, 1/alpha, force_limit, travel on, start, rate, k, a, eta1, eta2, 1/phi,
    theta_max, leak, gamma dt, low-pass gain, g1, g2, lo1, lo2, hi1, hi2, L, scaled centres
    (10), ESO matrix (10), GL weights (2 L)];
    s = [initialised, u (2), integral (2), ESO state (10), filtered sig (2), GL position,
    s (2), f_hat (2), theta (2 x 25), GL ring buffer (2 L x 2)].
    """
    inv_alpha, lim = p[2], p[3]
    k, a, eta1, eta2, inv_phi = p[7], p[8], p[9], p[10], p[11]
    theta_max, leak, gdt, lp = p[12], p[13], p[14], p[15]
    L = int(p[22])
    first = s[0] == 0.0
    if first:
        s[0] = 1.0
        for i in range(1, S_FIXED):
            s[i] = 0.0
    z = s[5:15]
    eso_step(p[33:43], z, m[2], m[3], s[1], s[2], first)
    ref = np.zeros(4)
    moved = travel_reference(p[4], p[5], p[6], m, ref)
    e = np.empty(2)
    v = np.empty(2)
    sig = np.empty(2)
    for i in range(2):
        e[i] = -m[2 + i]
        v[i] = -z[2 + i]
        if moved:
            e[i] = e[i] + ref[i]
            v[i] += ref[2 + i]
        if a == 1.0:
            sig[i] = e[i]
        else:
            sig[i] = (1.0 if e[i] > 0.0 else -1.0 if e[i] < 0.0 else 0.0) * abs(e[i]) ** a
    if lp != 1.0:   # band limit of the fractional differentiator
        for i in range(2):
            if first:
                s[15 + i] = sig[i]
            else:
                s[15 + i] += lp * (sig[i] - s[15 + i])
            sig[i] = s[15 + i]
    buf = s[S_FIXED:S_FIXED + 4 * L].reshape(2 * L, 2)
    if first:   # the history starts filled with the first sample
        for r in range(2 * L):
            buf[r, 0] = sig[0]
            buf[r, 1] = sig[1]
    d = np.empty((2, 2))
    s[17] = gl_push(p[P_FIXED:P_FIXED + 2 * L].reshape(2, L), buf, int(s[17]), sig, d)
    g1, g2, lo1, lo2, hi1, hi2 = p[16], p[17], p[18], p[19], p[20], p[21]
    m1 = np.empty(5)
    m2 = np.empty(5)
    xi = np.empty(25)
    for i in range(2):
        si = e[i] + k * d[0, i]
        # fuzzy compensator (20)-(22) on x = (int e, e)
        normalized_grades(s[3 + i], g1, p[23:28], lo1, hi1, m1)
        normalized_grades(e[i], g2, p[28:33], lo2, hi2, m2)
        theta = s[22 + 25 * i:47 + 25 * i]
        f_hat = 0.0
        for l1 in range(5):
            for l2 in range(5):
                xi[5 * l1 + l2] = m1[l1] * m2[l2]
                f_hat += theta[5 * l1 + l2] * xi[5 * l1 + l2]
        # (12) - (29): kp e + ki int(e) cancel, leaving the surface's reaching law
        sat = min(max(si * inv_phi, -1.0), 1.0)
        vi = v[i]
        vi += f_hat
        vi += k * d[1, i]
        vi += eta1 * si
        vi += eta2 * sat
        ui = vi * inv_alpha
        gain = gdt * si
        if abs(ui) > lim:
            # clamp the integral of e (fuzzy input x1) and freeze the adaptive law
            # where the force is saturated in the direction s asks for (u grows with s)
            if not (e[i] * ui > 0.0):
                s[3 + i] = s[3 + i] + e[i] * dt
            if si * ui > 0.0:
                gain = 0.0
            ui = min(max(ui, -lim), lim)
        else:
            s[3 + i] = s[3 + i] + e[i] * dt
        adaptive_law(theta, xi, gain, leak, theta_max)
        s[1 + i] = ui
        s[18 + i] = si
        s[20 + i] = f_hat
        u[i] = ui


class MFAFLCController(KernelController):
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

    KIND = 3
    step = staticmethod(mfaflc_step)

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
        self._S = None
        self.reset()

    def _window(self, dt: float) -> int:
        return max(1, int(round(self.memory / dt)))

    def params(self, dt: float) -> np.ndarray:
        """The kernel's parameter vector (see `mfaflc_step`), discretised for `dt`."""
        self.eso = LinearESO(self.alpha, self.eso_bandwidth, dt)
        L = self._window(dt)
        self.gl = ShortMemoryGL((self.lam - 1.0, self.lam), dt, L, prefill=True)
        lp = (1.0 - np.exp(-2.0 * np.pi * self.fo_filter_hz * dt)
              if self.fo_filter_hz > 0.0 else 1.0)
        fz = self.fuzzy
        lo1, hi1, lo2, hi2 = fz.bounds
        head = [self.kp, self.ki, self._inv_alpha, self.force_limit, *travel_params(self.travel),
                self.k, self.a, self.eta1, self.eta2, self._inv_phi, self.theta_max,
                1.0 - self.leakage * dt, self.gamma * dt, lp, fz._g1, fz._g2, lo1, lo2, hi1, hi2,
                float(L)]
        p = np.concatenate([head, fz._cg1, fz._cg2, self.eso._c.reshape(-1),
                            self.gl._wrev.reshape(-1)])
        assert p.size == P_FIXED + 2 * L
        return p

    def state_size(self, dt: float) -> int:
        """Length of the state vector (see `mfaflc_step`)."""
        return S_FIXED + 4 * self._window(dt)

    def _views(self) -> None:
        S = self._S
        self.u = self._pair(1)
        self.integral = self._pair(3)
        self.eso.y_hat = self._pair(5)
        self.eso.F_hat = self._pair(7)
        self.s = self._pair(18)
        self.f_hat = self._pair(20)
        theta = S[:, 22:72].reshape(S.shape[0], 2, 5, 5).transpose(2, 3, 1, 0)
        self.theta = theta[..., 0] if S.shape[0] == 1 else theta

    def reset(self) -> None:
        """Zero the integral, ESO, GL history, consequents and last command."""
        super().reset()
        if self._S is None:
            self.integral = None
            self.theta = None
            self.u = None
            self.s = None
            self.f_hat = None
