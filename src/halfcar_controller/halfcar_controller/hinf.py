"""H-infinity output feedback of the linearised half-car, designed once, run by `statespace`.

The generalised plant (docs/controllers.md, "H-infinity") is the nominal car of
`linear_model` between weights, in the manner of the classic active-suspension designs
(Sammier, Sename and Dugard 2003; Fialho and Balas 2002):

    w = [road front, road rear, noise of d_f, d_r, z1', z2']   (unit-size exogenous inputs)
    z = [Wc zc'', Wp theta'', Wt t_f, Wt t_r, kd d_f, kd d_r, Wu u1, Wu u2]
    y = [d_f, d_r, z1', z2'] + noise,   u = [u1, u2]

with the road height ``Wr w`` (a first-order low-pass: the ISO 8608 road's height falls
as 1/f), comfort weights ``Wc, Wp`` (low-pass to the top of the ISO 2631 band),
road holding ``Wt`` on the tyre deflections (low-pass above wheel hop), a constant
travel weight ``kd`` and the actuator-bandwidth weight ``Wu = ku (1 + s/wb) / (1 +
s/(100 wb))`` (cheap below the bandwidth wb, a hundred times dearer far above).

Synthesis: SLICOT SB10AD (slycot), the routine python-control's ``hinfsyn`` wraps,
asked for the central controller at a given gamma (job 4) inside a bisection on gamma
that accepts a gamma only when python-control's ``linfnorm`` of the closed loop proves
it (`synthesise`).  ``hinfsyn`` itself runs job 3, whose gamma search judges by
closed-loop stability alone: 20 s a design here, and a gamma the closed loop exceeds.
The continuous controller is discretised by Tustin at the loop's dt and run by
`statespace_step`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from halfcar_controller import linear_model as lm
from halfcar_controller.statespace import StateSpaceController

_Z = (0, 1, 12, 13, 8, 9)
"""Rows of `linear_model.OUTPUTS` weighted in z: zc'', theta'', t_f, t_r, d_f, d_r."""
_Y = (8, 9, 4, 5)
"""Rows of the measured y: d_f, d_r, z1', z2' (no feedthrough of u or the road)."""
_Y_IN_M = (6, 7, 2, 3)
"""Where those sit in the kernels' measurement vector m (`base.MEASUREMENT_SIZE`)."""


@dataclass(frozen=True)
class HinfWeights:
    """The weights of the generalised plant (module docstring); SI units."""

    heave_weight: float = 1.0          # Wc gain [1 per m/s^2]
    pitch_weight: float = 1.0          # Wp gain [1 per rad/s^2]
    comfort_hz: float = 8.0            # Wc, Wp corner [Hz]
    tyre_weight: float = 20.0          # Wt gain [1/m]
    tyre_hz: float = 20.0              # Wt corner [Hz]
    travel_weight: float = 10.0        # kd [1/m]
    force_weight: float = 4.0e-4       # ku [1/N]
    actuator_hz: float = 5.0           # wb / 2 pi [Hz]
    road_amplitude: float = 0.02       # Wr gain [m]
    road_hz: float = 1.0               # Wr corner [Hz]
    deflection_noise: float = 1.0e-3   # [m]
    velocity_noise: float = 1.0e-2     # [m/s]


def _lowpass(k, hz):
    """``k w / (s + w)`` as (A, B, C, D) of one state."""
    w = 2.0 * math.pi * hz
    return np.array([[-w]]), np.array([[1.0]]), np.array([[k * w]]), np.array([[0.0]])


def _lead(k, hz, ratio=100.0):
    """``k (1 + s/w) / (1 + s/(ratio w))`` as (A, B, C, D) of one state."""
    w = 2.0 * math.pi * hz
    wh = ratio * w
    # k (s/w + 1) / (s/wh + 1) = k ratio + k (1 - ratio) wh / (s + wh)
    return (np.array([[-wh]]), np.array([[1.0]]), np.array([[k * (1.0 - ratio) * wh]]),
            np.array([[k * ratio]]))


def _gain(k):
    return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[float(k)]])


def _blockdiag(parts):
    """Block-diagonal (A, B, C, D) of SISO systems given as (A, B, C, D)."""
    n = sum(p[0].shape[0] for p in parts)
    m = len(parts)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, n)), np.zeros((m, m))
    i = 0
    for j, (a, b, c, d) in enumerate(parts):
        k = a.shape[0]
        A[i:i + k, i:i + k], B[i:i + k, j:j + 1], C[j:j + 1, i:i + k] = a, b, c
        D[j, j] = d[0, 0]
        i += k
    return A, B, C, D


def _series(first, second):
    """(A, B, C, D) of ``second * first`` (first's output feeds second)."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    return A, B, C, D2 @ D1


def generalised_plant(w: HinfWeights, p=None):
    """(A, B, C, D) of P: inputs [w (6), u (2)], outputs [z (8), y (4)] (module docstring)."""
    car = lm.linear_halfcar(p)
    A, B, C, D = car.select()
    Bu, Br = B[:, list(lm.FORCE)], B[:, list(lm.ROAD)]
    rows_z, rows_y = list(_Z), list(_Y)
    Du, Dr = D[:, list(lm.FORCE)], D[:, list(lm.ROAD)]
    # the open plant G: inputs [z01, z02, n (4), u1, u2]; outputs [raw z (8), y (4)]
    Bg = np.hstack([Br, np.zeros((8, 4)), Bu])
    Cg = np.vstack([C[rows_z], np.zeros((2, 8)), C[rows_y]])
    Dg = np.zeros((12, 8))
    Dg[:6, 0:2], Dg[:6, 6:8] = Dr[rows_z], Du[rows_z]
    Dg[6:8, 6:8] = np.eye(2)                       # raw z: the forces themselves
    Dg[8:12, 0:2], Dg[8:12, 6:8] = Dr[rows_y], Du[rows_y]
    Dg[8:12, 2:6] = np.eye(4)                      # y = C x + n
    w_in = _blockdiag([_lowpass(w.road_amplitude, w.road_hz)] * 2
                      + [_gain(w.deflection_noise)] * 2 + [_gain(w.velocity_noise)] * 2
                      + [_gain(1.0)] * 2)
    w_out = _blockdiag([_lowpass(w.heave_weight, w.comfort_hz),
                        _lowpass(w.pitch_weight, w.comfort_hz)]
                       + [_lowpass(w.tyre_weight, w.tyre_hz)] * 2
                       + [_gain(w.travel_weight)] * 2
                       + [_lead(w.force_weight, w.actuator_hz)] * 2 + [_gain(1.0)] * 4)
    return _series(_series(w_in, (car.A, Bg, Cg, Dg)), w_out)


@dataclass(frozen=True)
class HinfDesign:
    """A synthesis: the continuous controller ``u = K y`` and its gammas."""

    Ak: np.ndarray
    Bk: np.ndarray
    Ck: np.ndarray
    Dk: np.ndarray
    gamma: float
    """the gamma the controller is designed for: the smallest the bisection proved"""
    norm: float
    """the achieved norm ||T_zw||_inf of the weighted nominal closed loop (<= gamma)"""
    peak_hz: float
    """the frequency of that peak [Hz]"""
    lower: float
    """the largest gamma the bisection refuted: the optimum lies in (lower, gamma]"""


def _attempt(plant, gamma):
    """SB10AD's central controller at `gamma` (job 4) and its closed loop, or None when it
    is not a proof: unstable, or ||T_zw||_inf above `gamma`."""
    from slycot import sb10ad
    from control import linfnorm, ss

    A, B, C, D = plant
    try:
        out = sb10ad(A.shape[0], B.shape[1], C.shape[0], 2, 4, gamma, A, B, C, D, job=4)
    except Exception:   # noqa: BLE001 - slycot raises one error type per SLICOT code
        return None
    Ac, Bc, Cc, Dc = out[5:9]
    if np.linalg.eigvals(Ac).real.max() >= 0.0:
        return None
    norm, peak = linfnorm(ss(Ac, Bc, Cc, Dc))
    if not norm <= gamma:
        return None
    return out[1:5], float(norm), float(peak) / (2.0 * math.pi)


@functools.lru_cache(maxsize=16)
def synthesise(w: HinfWeights, p=None, rtol: float = 0.02) -> HinfDesign:
    """The H-infinity controller of `w` on the nominal car (cached: a design is pure).

    gamma is bisected: a gamma counts as achieved only when SB10AD's central controller
    at it gives a stable closed loop whose norm (``control.linfnorm``) is at most gamma
    (SB10AD's own gamma search judges by closed-loop stability alone, and its answer
    here was an infeasible gamma).  Raises ValueError when no gamma up to 1e4 works.
    """
    plant = generalised_plant(w, p)
    lo, hi = 0.0, 1.0
    best = _attempt(plant, hi)
    while best is None:
        lo, hi = hi, hi * 4.0
        if hi > 1.0e4:
            raise ValueError('hinf: no stabilising H-infinity controller with gamma <= 1e4 '
                             'for these weights; expected weights that keep the plant '
                             'stabilisable and detectable')
        best = _attempt(plant, hi)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        got = _attempt(plant, mid)
        if got is None:
            lo = mid
        else:
            hi, best = mid, got
    (Ak, Bk, Ck, Dk), norm, peak = best
    return HinfDesign(*(np.asarray(M) for M in (Ak, Bk, Ck, Dk)), hi, norm, peak, lo)


def closed_loop(design: HinfDesign, inputs, outputs, p=None):
    """(A, B, C, D) of the nominal linear car under ``u = K y`` from `inputs` (road
    columns of `linear_model.INPUTS`) to `outputs` (rows of `linear_model.OUTPUTS`)."""
    car = lm.linear_halfcar(p)
    A, B, C, D = car.select()
    B1, B2 = B[:, list(inputs)], B[:, list(lm.FORCE)]
    C1, C2 = C[list(outputs)], C[list(_Y)]
    D11 = D[np.ix_(list(outputs), list(inputs))]
    D12 = D[np.ix_(list(outputs), list(lm.FORCE))]
    Ak, Bk, Ck, Dk = design.Ak, design.Bk, design.Ck, design.Dk
    Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
    Bcl = np.vstack([B1, np.zeros((Ak.shape[0], B1.shape[1]))])
    Ccl = np.hstack([C1 + D12 @ Dk @ C2, D12 @ Ck])
    return Acl, Bcl, Ccl, D11


def tustin(design: HinfDesign, dt: float):
    """The controller discretised by Tustin at `dt`: (Ad, Bd, Cd, Dd), u_k = Cd x_k + Dd y_k."""
    Ak, Bk, Ck, Dk = design.Ak, design.Bk, design.Ck, design.Dk
    n = Ak.shape[0]
    eye = np.eye(n)
    F = np.linalg.inv(eye - 0.5 * dt * Ak)
    Ad = F @ (eye + 0.5 * dt * Ak)
    Bd = F @ Bk * dt
    Cd = Ck @ F
    Dd = Dk + 0.5 * dt * Ck @ F @ Bk
    return Ad, Bd, Cd, Dd


class HinfController(StateSpaceController):
    """The H-infinity controller of `weights` (module docstring), saturated.

    Attributes `gamma` (the design's) and `norm` (the achieved ||T_zw||_inf of the
    weighted nominal closed loop, at most `gamma`).
    """

    def __init__(self, weights: HinfWeights, force_limit: float = 2500.0):
        self.weights = weights
        self.hinf = synthesise(weights)
        self.gamma, self.norm = self.hinf.gamma, self.hinf.norm
        super().__init__(self._design, force_limit=force_limit, name='H-infinity')

    def design_metrics(self) -> dict:
        """The design's numbers, for a run's metrics: gamma, the achieved norm, its peak."""
        return {'hinf_gamma': self.gamma, 'hinf_norm': self.norm,
                'hinf_peak_hz': self.hinf.peak_hz}

    def _design(self, dt: float):
        Ad, Bd, Cd, Dd = tustin(self.hinf, dt)
        n = Ad.shape[0]
        B, D = np.zeros((n, 10)), np.zeros((2, 10))
        B[:, list(_Y_IN_M)], D[:, list(_Y_IN_M)] = Bd, Dd
        return Ad, B, Cd, D, np.zeros((n, 2))
