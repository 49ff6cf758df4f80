"""LQR and LQG of the linearised half-car, designed once, run by `statespace`.

LQR (continuous, python-control ``lqr``) minimises

    J = int( q_h zc''^2 + q_p theta''^2 + q_d (d_f^2 + d_r^2) + q_t (t_f^2 + t_r^2)
             + r (u1^2 + u2^2) ) dt

on `linear_model.linear_halfcar` of the nominal car, the road a disturbance held at zero
in the design (t = zw - z0: tyre deflections).  zc'' and theta'' depend on u directly,
so the weights become ``Q = Cz' W Cz``, ``N = Cz' W Dz``, ``R = Dz' W Dz + r I``
(docs/controllers.md, "LQR").  The law ``u = -K x`` needs the full state; it is taken
from the measurement as ``x = T m`` (`linear_model.state_from_measurement`), which uses
the corner heights z1, z2: a simulator's signal, not an ECU's.  LQR is the reference.

LQG is the same K on a discrete Kalman filter (ZOH model at the loop's dt) of the ECU's
signals only (`linear_model.SENSORS`: corner velocities and accelerations, deflections
and their rates), the road heights its process noise.  The measured accelerations at
t_k carry the force of the step before (the plant's outputs are taken before the new
command), so the filter keeps u_{k-1} as a state; it is told the saturated force.
"""

from __future__ import annotations

import numpy as np

from halfcar_plant.model import VehicleParams

from halfcar_controller import linear_model as lm
from halfcar_controller.statespace import StateSpaceController

_Z = (0, 1, 8, 9, 12, 13)
"""Output rows of the cost: zc'', theta'', d_f, d_r, t_f, t_r (`linear_model.OUTPUTS`)."""


def _dot(*mats):
    """The matrix product of `mats`, summed elementwise (no BLAS): the same bits whatever
    OpenBLAS's thread count (``np.linalg.inv`` of the same 8 x 8 matrix differed in the last
    bits between 1 and 2 threads, so the ROS node and ``halfcar run`` designed different
    filters)."""
    out = np.asarray(mats[0], dtype=float)
    for m in mats[1:]:
        out = (out[:, :, None] * np.asarray(m, dtype=float)[None, :, :]).sum(axis=1)
    return out


def _solve(A, B):
    """X with A X = B by Gauss-Jordan elimination with partial pivoting, in elementwise
    numpy (no LAPACK, for the reason of `_dot`)."""
    n = A.shape[0]
    T = np.hstack([np.array(A, dtype=float), np.array(B, dtype=float)])
    for i in range(n):
        k = i + int(np.argmax(np.abs(T[i:, i])))
        T[[i, k]] = T[[k, i]]
        T[i] = T[i] / T[i, i]
        for j in range(n):
            if j != i:
                T[j] = T[j] - T[j, i] * T[i]
    return T[:, n:]


def lqr_gain(q_heave, q_pitch, q_travel, q_tyre, r_force, p: VehicleParams | None = None):
    """K (2, 8) of the continuous LQR of the module docstring, and the closed-loop poles."""
    import control

    A, B, Cz, Dz = lm.linear_halfcar(p).select(lm.FORCE, _Z)
    W = np.diag([q_heave, q_pitch, q_travel, q_travel, q_tyre, q_tyre])
    Q = _dot(Cz.T, W, Cz)
    N = _dot(Cz.T, W, Dz)
    R = _dot(Dz.T, W, Dz) + r_force * np.eye(2)
    Q, R = (Q + Q.T) / 2, (R + R.T) / 2   # symmetric to the last bit (python-control checks)
    K, _, poles = control.lqr(A, B, Q, R, N, method='scipy')   # the same with or without slycot
    return np.asarray(K), np.asarray(poles)


def zoh(p: VehicleParams | None, dt: float):
    """``(Ad, Bd)`` of the linear half-car held over `dt` (inputs u1, u2, z01, z02)."""
    import control

    A, B, C, D = lm.linear_halfcar(p).select()
    d = control.c2d(control.ss(A, B, C, D), dt, method='zoh')
    return np.asarray(d.A), np.asarray(d.B)


def kalman_gain(p: VehicleParams | None, dt: float, road_sigma: float, sensor_sigma):
    """Filter gain M (8, 8) of the steady-state discrete Kalman filter on `linear_model.SENSORS`.

    Process noise: each road height a white sequence of std `road_sigma` [m] per sample;
    measurement noise: independent, std `sensor_sigma` (8,) in the units of the sensors.
    """
    import control

    Ad, Bd = zoh(p, dt)
    Cs = lm.linear_halfcar(p).C[list(lm.SENSORS)]
    G = Bd[:, list(lm.ROAD)]
    Qd = road_sigma**2 * _dot(G, G.T)
    Rn = np.diag(np.asarray(sensor_sigma, dtype=float) ** 2)
    P, _, _ = control.dare(Ad.T, Cs.T, (Qd + Qd.T) / 2, Rn, method='scipy')   # as lqr_gain
    P = np.asarray(P)
    S = _dot(Cs, P, Cs.T) + Rn
    return _solve((S + S.T) / 2, _dot(Cs, P.T)).T    # P Cs' S^-1, S symmetric


class LQRController(StateSpaceController):
    """Full-state LQR ``u = -K T m``, saturated (module docstring): a static gain."""

    def __init__(self, K, p: VehicleParams | None = None, force_limit: float = 2500.0):
        self.K = np.asarray(K, dtype=float)
        self.gain = -_dot(self.K, lm.state_from_measurement(p))
        super().__init__(self._design, force_limit, 'LQR')

    def _design(self, dt: float):
        return np.zeros((0, 0)), np.zeros((0, 10)), np.zeros((2, 0)), self.gain, np.zeros((0, 2))


class LQGController(StateSpaceController):
    """LQR's K on a Kalman filter of the ECU's signals (module docstring).

    Controller state ``[x_hat (8, predicted), u_prev (2)]``; per sample, with ``y = S m``
    the sensors and ``e = y - Cs x_hat - Ds u_prev`` the innovation:
    ``x_f = x_hat + M e``, ``u = sat(-K x_f)``, ``x_hat <- Ad x_f + Bd u``, ``u_prev <- u``.
    """

    def __init__(self, K, road_sigma: float, sensor_sigma, p: VehicleParams | None = None,
                 force_limit: float = 2500.0):
        self.K = np.asarray(K, dtype=float)
        self.p = p
        self.road_sigma = float(road_sigma)
        self.sensor_sigma = np.asarray(sensor_sigma, dtype=float)
        super().__init__(self._design, force_limit, 'LQG')

    def _design(self, dt: float):
        p, K = self.p, self.K
        sys = lm.linear_halfcar(p)
        Ad, Bd = zoh(p, dt)
        Bu = Bd[:, list(lm.FORCE)]
        rows = list(lm.SENSORS)
        Cs, Ds = sys.C[rows], sys.D[rows][:, list(lm.FORCE)]
        S = np.eye(10)[[r - lm.MEASUREMENT[0] for r in rows]]   # sensors of m
        M = kalman_gain(p, dt, self.road_sigma, self.sensor_sigma)
        F = np.eye(8) - _dot(M, Cs)           # x_f = F x_hat - M Ds u_prev + M S m
        A = np.zeros((10, 10))
        A[:8, :8] = _dot(Ad, F)
        A[:8, 8:] = -_dot(Ad, M, Ds)
        B = np.vstack([_dot(Ad, M, S), np.zeros((2, 10))])
        E = np.vstack([Bu, np.eye(2)])
        C = np.hstack([-_dot(K, F), _dot(K, M, Ds)])
        D = -_dot(K, M, S)
        return A, B, C, D, E
