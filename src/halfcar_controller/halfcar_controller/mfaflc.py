"""Model-free adaptive fuzzy logic control (MFAFLC), eqs. (14)-(31) of the paper.

Per loop (front, rear), ``y`` the body corner velocity [m/s], ``e = y* - y``:

* ESO: ``F_hat`` of the ultra-local model ``y' = F + alpha u`` (see `eso`), fed the
  applied force *without* the fuzzy compensator's share (below).
* Fractional sliding surface (19), read with ``sig(e)^a = |e|^a sgn(e)``:

      s = e + k D^(lambda-1) sig(e)^a,   s' = e' + k D^lambda sig(e)^a,  1 < lambda < 2,

  both derivatives by one short-memory Grunwald-Letnikov operator (`fractional`),
  its history prefilled with the first sample, on ``sig(e)^a`` passed through an
  optional first-order low-pass (``fo_filter_hz``, docs/controllers.md section 5.2).
  Order lambda - 1 is the GL sum by blocks (`gl_partitioned`); order lambda follows
  from it exactly, window and all (`next_order`: GL weights of order q + 1 are the
  first difference of those of order q), so one sum of L taps serves both.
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

import functools

import numpy as np

from halfcar_plant.jit import kernel

from halfcar_controller.base import KernelController
from halfcar_controller.eso import LinearESO, eso_step
from halfcar_controller.fractional import ShortMemoryGL, gl_weights
from halfcar_controller.gl_partitioned import (param_size, pgl_prefill, pgl_push, plan,
                                              state_size)
from halfcar_controller.fuzzy import (FuzzyBasis, exp_into, gaussian_sets, grade_arguments,
                                      normalise_grades)
from halfcar_controller.pid import travel_params, travel_values

P_FIXED = 47
"""Parameter vector: 47 scalars (see `mfaflc_step`), then the GL sum's plan
(`gl_partitioned.plan` of order lambda - 1's weights)."""
S_FIXED = 76
"""State vector: 76 scalars (see `mfaflc_step`), then the GL sum's state
(`gl_partitioned.state_size`), then `next_order`'s (`next_order_size`), then the work area
(`S_WORK`)."""
S_WORK = 108
"""Per-step work arrays of `mfaflc_step`, kept in the state so that a step allocates nothing."""


@kernel(inline=True)
def adaptive_law(theta, psi, gain, decay, theta_max):
    """Adaptive law (31) of one loop, in place: theta <- proj(decay theta + gain psi).

    `theta`, `psi` (25,): consequents and odd fuzzy regressor; `gain` = gamma dt s,
    0 while adaptation is frozen (force saturated in the direction s asks for);
    `decay` = 1 - nu dt |s| (e-modification); projection onto ``|theta_l| <= theta_max``.
    """
    for q in range(theta.shape[0]):
        th = theta[q]
        if decay != 1.0:
            th *= decay
        th += gain * psi[q]
        theta[q] = max(min(th, theta_max), -theta_max)


def next_order_size(window: int) -> int:
    """Length of `next_order`'s state: the ring position, the last order-q sums of both
    signals, the last L samples of both."""
    return 3 + 2 * window


_next_order_size = kernel(next_order_size)   # its compiled copy, for `mfaflc_step`


def next_order_params(gl: ShortMemoryGL) -> list:
    """``[1/h, tail, const]`` of `next_order` for `gl`'s orders (q, q + 1): ``tail =
    h^-(q+1) w^(q)_(L-1)`` and ``const`` the sum of order q's scaled weights (what a constant
    signal's order-q sum is, per unit)."""
    q, q1 = gl.orders
    if q1 != q + 1.0:
        raise ValueError(f'orders {q!r}, {q1!r}: next_order needs q and q + 1')
    w = gl_weights(q, gl.window)
    return [1.0 / gl.dt, gl.dt ** (-q1) * w[-1], float(np.sum(gl._wrev[0]))]


@functools.lru_cache(maxsize=8)
def _gl_part(lam: float, dt: float, window: int) -> np.ndarray:
    """The GL sum's share of MFAFLC's parameter vector (orders lambda - 1 and lambda over
    `window` samples of `dt`): `next_order_params` and the `plan` of order lambda - 1.  The
    same for every controller of a study, so built once (~40 us of weights and hashing a
    run; read-only, copied into each vector)."""
    gl = ShortMemoryGL((lam - 1.0, lam), dt, window, prefill=True)
    part = np.concatenate([next_order_params(gl), plan(gl._wrev[:1])])
    part.setflags(write=False)
    return part


@kernel(nrt=False)
def next_order_prefill(r, f, const):
    """Start `next_order`'s state `r` as if both signals had always been `f` (2,): their
    order-q sums then were ``const * f``."""
    L = (r.shape[0] - 3) // 2
    r[0] = 0.0
    r[1] = const * f[0]
    r[2] = const * f[1]
    for j in range(L):
        r[3 + j] = f[0]
        r[3 + L + j] = f[1]


@kernel(nrt=False)
def next_order(r, f, d, inv_h, tail):
    """The GL sums of order q + 1 from those of order q, over the same window of L taps.

    The weights of order q + 1 are the first difference of those of order q
    (``(1 - z)^(q+1) = (1 - z) (1 - z)^q``), so over the last L samples
    ``sum_(j<L) w^(q+1)_j x_(k-j) = A_k - A_(k-1) + w^(q)_(L-1) x_(k-L)``, ``A_k``
    the order-q sum (docs/controllers.md section 5.2); scaled by ``h^-(q+1)``:
    ``D^(q+1)_k = (D^q_k - D^q_(k-1)) / h + tail x_(k-L)``.  `f` (2,) the new
    samples, ``d[0:2]`` their order-q sums (given), ``d[2:4]`` the order q + 1 ones
    (written); `r` holds the ring position, the last order-q sums and the last L
    samples (`next_order_size`).
    """
    L = (r.shape[0] - 3) // 2
    pos = int(r[0])
    for c in range(2):
        old = r[3 + c * L + pos]   # x_(k-L)
        r[3 + c * L + pos] = f[c]
        d[2 + c] = (d[c] - r[1 + c]) * inv_h + tail * old
        r[1 + c] = d[c]
    r[0] = pos + 1 if pos + 1 < L else 0


@kernel(nrt=False)
def mfaflc_step(p, s, m, dt, u):
    """One MFAFLC update (module docstring) for one vehicle; allocates nothing.

    p = [1/alpha, force_limit, travel on, start, rate, k, a, eta1, eta2, 1/phi, theta_max,
    nu dt, gamma dt, low-pass gain, washout w, g1, g2, lo1, lo2, hi1, hi2, L, scaled centres
    (10), ESO matrix (10), fuzzy inputs (0: washed-out int e and e, 1: deflection and its
    rate), their low-pass gain, 1/h, `next_order`'s tail, the sum of order lambda - 1's
    scaled weights, the GL sum's plan (`gl_partitioned`, order lambda - 1)];
    s = [initialised, u (2), x1 (2), ESO state (10), filtered sig (2), unused (1), s (2),
    f_hat (2), u_f (2), theta (2 x 25), filtered deflection rate (2), the GL sum's state
    (front and rear), `next_order`'s state, work (S_WORK)]; with suspension inputs x1 holds
    the filtered deflection.  The work area (e, v, sig (2 each), GL derivatives (4: order
    lambda - 1 front, rear, then order lambda), the grades' exponents (20), the grades
    (front: x1's 5, x2's 5; then rear), psi (front, rear: 2 x 25)) carries nothing from one
    step to the next.  The 20 grades of both corners go through one vector loop of `exp_into`
    (the same bits as `fuzzy.normalized_grades` of each input).
    """
    inv_alpha, lim = p[0], p[1]
    k, a, eta1, eta2, inv_phi = p[5], p[6], p[7], p[8], p[9]
    theta_max, nudt, gdt, lp, w = p[10], p[11], p[12], p[13], p[14]
    suspension_inputs = p[42] != 0.0
    lpf = p[43]
    first = s[0] == 0.0
    if first:
        s[0] = 1.0
        for i in range(1, S_FIXED):
            s[i] = 0.0
    z = s[5:15]
    # the ESO integrates the applied force without the fuzzy share
    eso_step(p[32:42], z, m[2], m[3], s[1] - s[22], s[2] - s[23], first)
    moved, r0, r1, r2, r3 = travel_values(p[2], p[3], p[4], m)
    wk = s[s.shape[0] - S_WORK:]
    e = wk[0:2]
    v = wk[2:4]
    sig = wk[4:6]
    d = wk[6:10]   # order lambda - 1 front, rear; order lambda front, rear
    ga = wk[10:34]   # 20 and 4 of padding: three vectors of 8, no scalar remainder
    gr = wk[34:58]
    psi = wk[58:108]
    for i in range(2):
        e[i] = -m[2 + i]
        v[i] = -z[2 + i]
        if moved:
            e[i] = e[i] + (r0 if i == 0 else r1)
            v[i] += r2 if i == 0 else r3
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
    ring = s.shape[0] - S_WORK - _next_order_size(int(p[21]))
    if first:   # the history starts filled with the first sample
        pgl_prefill(p[P_FIXED:], s[S_FIXED:ring], sig, 1)
        next_order_prefill(s[ring:s.shape[0] - S_WORK], sig, p[46])
    pgl_push(p[P_FIXED:], s[S_FIXED:ring], sig, d[0:2])   # order lambda - 1
    next_order(s[ring:s.shape[0] - S_WORK], sig, d, p[44], p[45])   # order lambda
    g1, g2, lo1, lo2, hi1, hi2 = p[15], p[16], p[17], p[18], p[19], p[20]
    # fuzzy compensator (20)-(22) on x = (washed-out int e, e): the grades of both corners
    for i in range(2):
        if suspension_inputs:   # x1 holds the filtered deflection, s[74 + i] its rate
            if first:
                s[3 + i] = m[6 + i]
                s[74 + i] = m[8 + i]
            else:
                s[3 + i] += lpf * (m[6 + i] - s[3 + i])
                s[74 + i] += lpf * (m[8 + i] - s[74 + i])
        grade_arguments(s[3 + i], g1, p[22:27], lo1, hi1, ga, 10 * i)
        grade_arguments(s[74 + i] if suspension_inputs else e[i], g2, p[27:32], lo2, hi2, ga,
                        10 * i + 5)
    for j in range(20, 24):
        ga[j] = 0.0
    exp_into(ga, gr)
    for j in range(4):
        normalise_grades(gr, 5 * j)
    # odd regressor psi(x) = xi(x) - xi(-x) of both corners (the centres are symmetric, so
    # xi(-x) is xi reversed) and f_hat = theta^T psi: the two sums side by side, each in its
    # own order (two dependency chains at once)
    f0 = 0.0
    f1 = 0.0
    for l1 in range(5):
        for l2 in range(5):
            q = 5 * l1 + l2
            p0 = gr[l1] * gr[5 + l2] - gr[4 - l1] * gr[9 - l2]
            p1 = gr[10 + l1] * gr[15 + l2] - gr[14 - l1] * gr[19 - l2]
            psi[q] = p0
            psi[25 + q] = p1
            f0 += s[24 + q] * p0
            f1 += s[49 + q] * p1
    for i in range(2):
        si = e[i] + k * d[i]
        # base law (12) - (29): the surface's reaching law through the ESO
        sat = min(max(si * inv_phi, -1.0), 1.0)
        vi = v[i]
        vi += k * d[2 + i]
        vi += eta1 * si
        vi += eta2 * sat
        f_hat = f0 if i == 0 else f1
        u_f = f_hat * inv_alpha
        ui = vi * inv_alpha + u_f
        if not suspension_inputs:
            s[3 + i] = s[3 + i] + (e[i] - w * s[3 + i]) * dt
        gain = gdt * si
        if abs(ui) > lim:
            if si * ui > 0.0:   # saturated in the direction s asks for: freeze
                gain = 0.0
            ui = min(max(ui, -lim), lim)
        adaptive_law(s[24 + 25 * i:49 + 25 * i], psi[25 * i:25 * i + 25], gain,
                     1.0 - nudt * abs(si), theta_max)
        s[1 + i] = ui
        s[18 + i] = si
        s[20 + i] = f_hat
        s[22 + i] = u_f
        u[i] = ui


class MFAFLCController(KernelController):
    """ESO + adaptive fuzzy fractional-order sliding-mode compensator.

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

    KIND = 3
    step = staticmethod(mfaflc_step)

    def __init__(self, alpha, eso_bandwidth, lam, k, a, eta1, eta2, phi, gamma, theta_max,
                 e_mod, int_range, err_range, sigma_ratio, memory, force_limit=2500.0,
                 travel_protection=None, fo_filter_hz=0.0, washout=2.0, fuzzy_inputs=0,
                 fuzzy_input_hz=0.0):
        if not 1.0 < lam < 2.0:
            raise ValueError(f'lambda = {lam!r}: expected 1 < lambda < 2 (eq. 19)')
        self.alpha = float(alpha)
        self.lam, self.k, self.a = float(lam), float(k), float(a)
        self.eta1, self.eta2, self.phi = float(eta1), float(eta2), float(phi)
        self.gamma, self.theta_max, self.e_mod = float(gamma), float(theta_max), float(e_mod)
        self.washout = float(washout)
        self.fuzzy_inputs = int(fuzzy_inputs)
        self.fuzzy_input_hz = float(fuzzy_input_hz)
        self.force_limit = float(force_limit)
        self.travel = travel_protection
        self.eso_bandwidth, self.memory = float(eso_bandwidth), float(memory)
        self.eso = None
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
        lp = (1.0 - np.exp(-2.0 * np.pi * self.fo_filter_hz * dt)
              if self.fo_filter_hz > 0.0 else 1.0)
        lpf = (1.0 - np.exp(-2.0 * np.pi * self.fuzzy_input_hz * dt)
               if self.fuzzy_input_hz > 0.0 else 1.0)
        fz = self.fuzzy
        lo1, hi1, lo2, hi2 = fz.bounds
        head = [self._inv_alpha, self.force_limit, *travel_params(self.travel),
                self.k, self.a, self.eta1, self.eta2, self._inv_phi, self.theta_max,
                self.e_mod * dt, self.gamma * dt, lp, self.washout, fz._g1, fz._g2,
                lo1, lo2, hi1, hi2, float(L)]
        p = np.concatenate([head, fz._cg1, fz._cg2, self.eso._c.reshape(-1),
                            [float(self.fuzzy_inputs), lpf], _gl_part(self.lam, dt, L)])
        assert p.size == P_FIXED + param_size(1, L)
        return p

    def state_size(self, dt: float) -> int:
        """Length of the state vector (see `mfaflc_step`)."""
        L = self._window(dt)
        return S_FIXED + state_size(1, L) + next_order_size(L) + S_WORK

    def _views(self) -> None:
        S = self._S
        self.u = self._pair(1)
        self.x1 = self._pair(3)
        self.eso.y_hat = self._pair(5)
        self.eso.F_hat = self._pair(7)
        self.s = self._pair(18)
        self.f_hat = self._pair(20)
        self.u_f = self._pair(22)
        theta = S[:, 24:74].reshape(S.shape[0], 2, 5, 5).transpose(2, 3, 1, 0)
        self.theta = theta[..., 0] if S.shape[0] == 1 else theta

    def reset(self) -> None:
        """Zero x1, ESO, GL history, consequents and last command."""
        super().reset()
        if self._S is None:
            self.x1 = None
            self.theta = None
            self.u = None
            self.u_f = None
            self.s = None
            self.f_hat = None
