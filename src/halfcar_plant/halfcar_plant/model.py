"""The nonlinear half-car of the seed paper, equations (1)-(5) and (7)-(10).

State vector ``x`` (generalised coordinates, measured from static equilibrium,
so gravity does not appear; derivation and sign conventions in docs/model.md):

=====  ==========  ===================================  ========
index  name        meaning                              unit
=====  ==========  ===================================  ========
0      zc          body heave at the centre of mass     m, up
1      theta       body pitch, front up                 rad
2      zf          front wheel height                   m, up
3      zr          rear wheel height                    m, up
4      zc_dot      heave rate                           m/s
5      theta_dot   pitch rate                           rad/s
6      zf_dot      front wheel rate                     m/s
7      zr_dot      rear wheel rate                      m/s
=====  ==========  ===================================  ========

Input vector ``w = [u1, u2, z01, z02]``: actuator forces [N] (positive pushes
the body up and the wheel down) and road heights under the wheels [m].

The equations are written once, as kernels on one vehicle (floats and
float64 arrays, compiled by numba when available: `halfcar_plant.jit`).  The
array functions `derivatives` and `outputs` also take a trailing batch axis:
``x`` of shape (8,) or (8, N), ``w`` (4,) or (4, N), and a `VehicleParams`
whose fields are floats or arrays of shape (N,), applying the kernel per vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping, NamedTuple

import numpy as np

from halfcar_plant.jit import kernel
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve

GRAVITY = 9.8
"""m/s^2, the value of eq. (9)."""

NSTATES = 8
STATE_NAMES = ('zc', 'theta', 'zf', 'zr', 'zc_dot', 'theta_dot', 'zf_dot', 'zr_dot')


@dataclass(frozen=True)
class VehicleParams:
    """Half-car parameters (Table 1 of the paper), SI units.

    Pairs are ``[front, rear]``; any field may instead be an array with a
    trailing batch axis (shape (N,) for scalars, (2, N) for pairs).
    """

    M: Any = 500.0
    """sprung (body) mass [kg]"""
    J: Any = 910.0
    """body pitch inertia [kg m^2]"""
    a: Any = 1.5
    """centre of mass to front axle [m]"""
    b: Any = 1.5
    """centre of mass to rear axle [m]"""
    k: Any = (1.0e4, 1.0e4)
    """suspension stiffness k_f1, k_r1 [N/m]"""
    c: Any = (1000.0, 1000.0)
    """suspension damping b_f, b_r [N s/m]"""
    kt: Any = (1.0e5, 1.0e5)
    """tyre stiffness k_f2, k_r2 [N/m]"""
    mt: Any = (30.0, 30.0)
    """unsprung masses m_t1, m_t2 [kg]"""
    deflection_limit: Any = 0.1
    """suspension travel limit z_max of eq. (8) [m]"""
    force_limit: Any = 2500.0
    """actuator limit u_max of eq. (10) [N]"""

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, np.asarray(getattr(self, f.name), dtype=float))

    @property
    def coefficients(self) -> tuple:
        """``(M, J, a, b, k_f, k_r, c_f, c_r, kt_f, kt_r, m_f, m_r)``: floats for one
        vehicle, arrays for a batch (the form the equations consume)."""
        try:
            return self.__dict__['_coefficients']
        except KeyError:
            pass
        values = (self.M, self.J, self.a, self.b, self.k[0], self.k[1], self.c[0], self.c[1],
                  self.kt[0], self.kt[1], self.mt[0], self.mt[1])
        if all(np.ndim(v) == 0 for v in values):
            values = tuple(float(v) for v in values)
        self.__dict__['_coefficients'] = values  # frozen fields: the cache cannot go stale
        return values

    @property
    def vector(self) -> np.ndarray:
        """The coefficients as one float64 array (12,) or (12, N): the kernels' argument."""
        try:
            return self.__dict__['_vector']
        except KeyError:
            pass
        v = np.ascontiguousarray(np.array(np.broadcast_arrays(*self.coefficients), dtype=float))
        v.setflags(write=False)
        self.__dict__['_vector'] = v
        return v

    @property
    def wheelbase(self) -> np.ndarray:
        """a + b [m]."""
        return self.a + self.b

    @property
    def static_tyre_load(self) -> np.ndarray:
        """Static tyre loads of eq. (9) [N], shape (2,) or (2, N)."""
        L = self.a + self.b
        return GRAVITY * np.stack([self.b * self.M / L + self.mt[0],
                                   self.a * self.M / L + self.mt[1]])

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any] | None = None) -> 'VehicleParams':
        """Build from ``plant_node`` parameter overrides (validated, defaults filled)."""
        return cls.from_values(resolve(PLANT_PARAMETERS, values, node='plant_node'))

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> 'VehicleParams':
        """Build from plant values already resolved against `PLANT_PARAMETERS` (not validated
        again; keys beyond the vehicle's, such as ``rate_hz``, are ignored)."""
        return cls(M=v['sprung_mass'], J=v['pitch_inertia'], a=v['a'], b=v['b'],
                   k=v['suspension_stiffness'], c=v['suspension_damping'],
                   kt=v['tyre_stiffness'], mt=v['unsprung_mass'],
                   deflection_limit=v['deflection_limit'], force_limit=v['force_limit'])

    @classmethod
    def stack(cls, vehicles) -> 'VehicleParams':
        """Batch several vehicles into one with a trailing axis of length N."""
        return cls(**{f.name: np.stack([getattr(v, f.name) for v in vehicles], axis=-1)
                      for f in fields(cls)})


OUTPUT_NAMES = ('heave_acc', 'pitch_acc', 'corner_pos', 'corner_vel', 'corner_acc', 'deflection',
                'deflection_rate', 'tyre_deflection', 'tyre_load')
NOUTPUTS = 16
"""Length of the flat output vector of `outputs_into`: two scalars, then seven pairs."""


POLY_BOUND = 0.35
"""|theta| [rad] up to which `sincos` is its polynomial (20 degrees; a run's pitch is a few)."""
SIN_COEFFS = (-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0, -1.0 / 39916800.0,
              1.0 / 6227020800.0)
"""Taylor coefficients of sin(t)/t - 1 in powers z, z^2, ... of z = t^2 (t^3/3! ... t^13/13!):
the first term left out, t^15/15!, is < 1.1e-19 on the bound (3e-19 of sin: 0.003 ulp)."""
COS_COEFFS = (1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0, 1.0 / 479001600.0)
"""Taylor coefficients of (cos(t) - 1 + z/2)/z^2 (t^4/4! ... t^12/12!): the first term left
out, t^14/14!, is < 4.7e-18 on the bound (0.04 ulp of cos)."""
_S1, _S2, _S3, _S4, _S5, _S6 = SIN_COEFFS
_C2, _C3, _C4, _C5, _C6 = COS_COEFFS


@kernel(inline=True)
def poly_sincos(t):
    """(sin t, cos t) by their Taylor polynomials, for |t| <= `POLY_BOUND` (at most 1 ulp from
    libm there): Horner in z = t^2, the leading terms added last (t + t z P(z);
    1 - (z/2 - z^2 Q(z))) so the result's rounding is that of one addition.  No call and no
    branch: the loop across vehicles (`halfcar_plant.lanes`) vectorises it."""
    z = t * t
    ps = _S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6))))
    pc = _C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))
    return t + t * (z * ps), 1.0 - (0.5 * z - z * (z * pc))


@kernel
def sincos(t):
    """(sin t, cos t) of the pitch: `poly_sincos` on |t| <= `POLY_BOUND`, libm beyond (and for
    a non-finite t).  The one definition every plant kernel uses, so the loop across vehicles,
    the ROS plant node and uncompiled Python give the same bits (docs/kernels.md)."""
    if abs(t) <= POLY_BOUND:
        return poly_sincos(t)
    return math.sin(t), math.cos(t)


@kernel(inline=True)
def motion(zc, th, zf, zr, zcd, thd, zfd, zrd, u1, u2, z01, z02, s, co,
           M, J, a, b, kf, kr, cf, cr, ktf, ktr, mf, mr):
    """`accelerations` on floats, with s, co = sin(th), cos(th) given: the one copy of the
    equations, which the loop across vehicles (`halfcar_plant.lanes`) inlines too."""
    d_f = zc + a * s - zf
    d_r = zc - b * s - zr
    dd_f = zcd + a * co * thd - zfd
    dd_r = zcd - b * co * thd - zrd
    F_f = kf * d_f + cf * dd_f
    F_r = kr * d_r + cr * dd_r
    return (s, co, d_f, d_r, dd_f, dd_r,
            (u1 + u2 - F_f - F_r) / M,
            co * (a * (u1 - F_f) - b * (u2 - F_r)) / J,
            (F_f - u1 - ktf * (zf - z01)) / mf,
            (F_r - u2 - ktr * (zr - z02)) / mr)


@kernel(nrt=False)
def accelerations(x, u1, u2, z01, z02, c):
    """The equations of motion, eq. (1) with (2), (3) and (5), for one vehicle.

    `x` is the state (8,), `c` the coefficient vector (12,) of
    `VehicleParams.vector`.  Returns the floats ``(sin theta, cos theta, d_f,
    d_r, d_f', d_r', zc'', theta'', zf'', zr'')``: deflections body point -
    wheel [m] (positive in extension), their rates [m/s], the accelerations.
    """
    s, co = sincos(x[1])
    return motion(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], u1, u2, z01, z02, s, co,
                  c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11])


@kernel(nrt=False)
def derivatives_into(x, w, c, out):
    """dx/dt of one vehicle into `out` (8,); `w` = [u1, u2, z01, z02] (4,)."""
    acc = accelerations(x, w[0], w[1], w[2], w[3], c)
    out[0] = x[4]
    out[1] = x[5]
    out[2] = x[6]
    out[3] = x[7]
    out[4] = acc[6]
    out[5] = acc[7]
    out[6] = acc[8]
    out[7] = acc[9]


@kernel(nrt=False)
def outputs_into(x, w, c, out):
    """The outputs of one vehicle into `out` (`NOUTPUTS`,), laid out as `OUTPUT_NAMES`."""
    s, co, d_f, d_r, dd_f, dd_r, zc_dd, th_dd, _, _ = accelerations(x, w[0], w[1], w[2], w[3], c)
    o, _ = output_values(x[0], x[2], x[3], x[4], x[5], w[2], w[3], c[2], c[3], c[8], c[9],
                         s, co, d_f, d_r, dd_f, dd_r, zc_dd, th_dd)
    for j in range(NOUTPUTS):
        out[j] = o[j]


@kernel(inline=True)
def output_values(zc, zf, zr, zcd, thd, z01, z02, a, b, ktf, ktr,
                  s, co, d_f, d_r, dd_f, dd_r, zc_dd, th_dd):
    """The outputs (`OUTPUT_NAMES`, a tuple of `NOUTPUTS` floats) and the pitch's angular term
    ``cos(theta) theta'' - sin(theta) theta'^2``, from the state, the road, the coefficients
    a, b, ktf, ktr and what `motion` returns: the one copy, which `outputs_into` and the loop
    across vehicles (`halfcar_plant.lanes`) inline."""
    ang_acc = co * th_dd - s * thd * thd
    tyre_f = zf - z01
    tyre_r = zr - z02
    return (zc_dd, th_dd, zc + a * s, zc - b * s, zcd + a * co * thd, zcd - b * co * thd,
            zc_dd + a * ang_acc, zc_dd - b * ang_acc, d_f, d_r, dd_f, dd_r, tyre_f, tyre_r,
            -ktf * tyre_f, -ktr * tyre_r), ang_acc


def _columns(fn, x, w, p, rows: int) -> np.ndarray:
    """Apply the one-vehicle kernel `fn` to `x` (8,) or each column of (8, N)."""
    x = np.asarray(x, dtype=float)
    w = np.asarray(w, dtype=float)
    c = p.vector
    if x.ndim == 1:
        out = np.empty(rows)
        fn(x, w, c, out)
        return out
    n = x.shape[1]
    out = np.empty((rows, n))
    w = np.broadcast_to(w.reshape(4, -1), (4, n))
    c = np.broadcast_to(c.reshape(12, -1), (12, n))
    col = np.empty(rows)
    for j in range(n):
        fn(np.ascontiguousarray(x[:, j]), np.ascontiguousarray(w[:, j]),
           np.ascontiguousarray(c[:, j]), col)
        out[:, j] = col
    return out


def suspension_forces(x, p: VehicleParams):
    """Deflections, their rates and the spring + damper forces, eqs. (2), (3), (5).

    Returns
    -------
    defl, defl_rate, force : tuple of (front, rear) pairs
        Deflection body point - wheel [m] (positive in extension), its rate
        [m/s], and ``F_s + F_d`` [N] (positive pulls body and wheel together).
    """
    o = _columns(outputs_into, x, np.zeros(4), p, NOUTPUTS)
    d, dd = (o[8], o[9]), (o[10], o[11])
    k, c = p.k, p.c
    return d, dd, (k[0] * d[0] + c[0] * dd[0], k[1] * d[1] + c[1] * dd[1])


def derivatives(t, x, w, p: VehicleParams) -> np.ndarray:
    """Right-hand side dx/dt of the half-car, eq. (1) with (2)-(5).

    The pitch moment arms are ``a cos(theta)`` and ``b cos(theta)``: the
    virtual-work form of eq. (1) for the kinematics of eq. (5), which keeps the
    undamped car conservative (the paper prints ``a``, equal to first order).

    Parameters
    ----------
    t : float
        Time [s] (unused: the model is time-invariant).
    x : array, shape (8,) or (8, N)
        State, see the module docstring.
    w : array, shape (4,) or (4, N)
        Inputs ``[u1, u2, z01, z02]`` [N, N, m, m].
    p : VehicleParams

    Returns
    -------
    array, shape of `x`
    """
    return _columns(derivatives_into, x, w, p, NSTATES)


class Outputs(NamedTuple):
    """What the plant publishes at one instant (SPEC section 2); pairs are [front, rear]."""

    heave_acc: Any
    """z_c'' [m/s^2]"""
    pitch_acc: Any
    """theta'' [rad/s^2]"""
    corner_pos: np.ndarray
    """z1 = zc + a sin(theta), z2 = zc - b sin(theta) [m]"""
    corner_vel: np.ndarray
    """their rates, the controllers' measured output y [m/s]"""
    corner_acc: np.ndarray
    """their accelerations [m/s^2]"""
    deflection: np.ndarray
    """z1 - zf, z2 - zr [m], positive in extension"""
    deflection_rate: np.ndarray
    """[m/s]"""
    tyre_deflection: np.ndarray
    """zf - z01, zr - z02 [m]"""
    tyre_load: np.ndarray
    """dynamic tyre load k_t (z0 - z_wheel) [N]: positive adds to the static load"""


def outputs(x, w, p: VehicleParams) -> Outputs:
    """Outputs of eq. (7) and the corner signals, at state `x` with inputs `w`."""
    return unpack_outputs(_columns(outputs_into, x, w, p, NOUTPUTS))


def unpack_outputs(o) -> Outputs:
    """`Outputs` from a flat vector (`NOUTPUTS`,) or (`NOUTPUTS`, N) of `outputs_into`."""
    return Outputs(o[0], o[1], o[2:4], o[4:6], o[6:8], o[8:10], o[10:12], o[12:14], o[14:16])


def energy(x, w, p: VehicleParams):
    """Kinetic + elastic energy [J] relative to static equilibrium on road `w`."""
    zc, th, zf, zr, zcd, thd, zfd, zrd = x
    (d_f, d_r), _, _ = suspension_forces(x, p)
    kinetic = 0.5 * (p.M * zcd**2 + p.J * thd**2 + p.mt[0] * zfd**2 + p.mt[1] * zrd**2)
    elastic = 0.5 * (p.k[0] * d_f**2 + p.k[1] * d_r**2
                     + p.kt[0] * (zf - w[2])**2 + p.kt[1] * (zr - w[3])**2)
    return kinetic + elastic


def linearised(p: VehicleParams):
    """Mass, damping and stiffness matrices of the model linearised at rest.

    Coordinates ``q = [zc, theta, zf, zr]``; ``M q'' + C q' + K q = B u + E z0``.
    Returns ``(Mm, C, K)`` as (4, 4) arrays for an unbatched `p`.
    """
    a, b = float(p.a), float(p.b)
    # Jacobian of the deflections [d_f, d_r] with respect to q at theta = 0
    G = np.array([[1.0, a, -1.0, 0.0], [1.0, -b, 0.0, -1.0]])
    ks, cs = np.diag(p.k), np.diag(p.c)
    Mm = np.diag([float(p.M), float(p.J), p.mt[0], p.mt[1]])
    K = G.T @ ks @ G + np.diag([0.0, 0.0, p.kt[0], p.kt[1]])
    C = G.T @ cs @ G
    return Mm, C, K
