"""Preview MPC: a condensed QP on the linear half-car, solved by OSQP (warm-started).

Every `hold_steps` plant steps (T = hold_steps dt) the controller solves, over N steps
of T (docs/controllers.md, "Preview MPC"),

    min  sum_j z_j' W z_j + r |u_j|^2 + x_N' P x_N + rho1 1's + rho2 |s|^2
    s.t. x_{j+1} = A x_j + Bu u_j + Br r_j           (ZOH of `linear_model` at T)
         |u_j| <= force_limit                        (hard)
         |d_j| / travel_limit <= 1 + s_d             (soft, j = 1..N, per corner)
         |F_j| / (ratio F_static) <= 1 + s_t          (soft: dynamic tyre load)
         s >= 0

z = [zc'', theta'', d_f, d_r, t_f, t_r] weighted as the LQR's cost, P the discrete
Riccati cost-to-go of that stage cost.  x_0 and the road now come from
`preview.RoadEstimator` (the ECU's signals only); the road over the horizon is the
estimate held, except the rear wheel's where the front wheel has been already:
`preview.FrontRoadPreview` (``preview: false`` holds the rear estimate too).  The first
force is applied and held for T; the estimator runs at every plant step.

This is a plain controller object (``update(t, meas, dt) -> u``): the graph runs it
through its Python path, the node calls the same object.  OSQP and scipy are imported
on demand.  OSQP's settings keep its answer a function of its inputs only
(``adaptive_rho_interval`` fixed, no time limit), so a run and its ROS twin agree.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from halfcar_plant.model import VehicleParams
from halfcar_plant.rundata import Measurement

from halfcar_controller import linear_model as lm
from halfcar_controller.base import pack_measurement
from halfcar_controller.preview import FrontRoadPreview, RoadEstimator

_Z = (0, 1, 8, 9, 12, 13)
"""Rows of `linear_model.OUTPUTS` in the stage cost: zc'', theta'', d_f, d_r, t_f, t_r."""
_TRAVEL, _TYRE = (8, 9), (14, 15)
"""Constrained rows: the deflections and the dynamic tyre loads."""

OSQP_SETTINGS = dict(verbose=False, warm_starting=True, polishing=False, eps_abs=1e-3,
                     eps_rel=1e-3, max_iter=60, adaptive_rho=True, adaptive_rho_interval=25,
                     check_termination=5)
"""Fixed settings: rho adapted every 25 iterations, never by the clock (OSQP's interval 0
would time its own setup), so the answer depends on the inputs only; at most 60
iterations a solve (the next solve starts from this one's answer)."""
CONSTRAINT_STRIDE = 2
"""Travel and tyre load are constrained at every second step of the horizon (j = 2, 4, ...,
N): half the rows (docs/controllers.md, "Preview MPC", the cost per solve)."""


@dataclass(frozen=True)
class MPCSettings:
    """Everything the QP and the estimator are built from (SI units)."""

    force_limit: float = 2500.0
    heave_weight: float = 1.0
    pitch_weight: float = 1.0
    travel_weight: float = 100.0
    tyre_weight: float = 1600.0
    force_weight: float = 1.6e-7
    travel_limit: float = 0.08
    tyre_load_ratio: float = 0.6
    horizon: int = 20
    hold_steps: int = 10
    preview: bool = True
    speed: float = 15.0
    wheelbase: float = 3.0
    road_gq: float = 1024e-6
    slack_weight: float = 1.0e4


def _stack(Ad, Bu, Br, n):
    """Prediction matrices: x_j = Phi[j] x0 + Gam[j] U + Psi[j] R, j = 0..n (lists)."""
    nx = Ad.shape[0]
    Phi, Gam, Psi = [np.eye(nx)], [np.zeros((nx, 2 * n))], [np.zeros((nx, 2 * n))]
    for j in range(n):
        Phi.append(Ad @ Phi[-1])
        g = Ad @ Gam[-1]
        g[:, 2 * j:2 * j + 2] += Bu
        Gam.append(g)
        p = Ad @ Psi[-1]
        p[:, 2 * j:2 * j + 2] += Br
        Psi.append(p)
    return Phi, Gam, Psi


@functools.lru_cache(maxsize=8)
def build_qp(s: MPCSettings, dt: float):
    """The QP's fixed parts (cached: pure); see the module docstring.

    Returns a dict: ``P`` (nv, nv) Hessian, ``Fx`` (nv, 8) and ``Fr`` (nv, 2N) of the
    linear term q = Fx x0 + Fr R, ``A`` (m, nv) constraint rows, ``bx`` (m, 8) and ``br``
    (m, 2N) their offsets, ``l0``, ``u0`` the bounds at x0 = 0, R = 0.
    """
    from scipy.linalg import expm, solve_discrete_are

    car = lm.linear_halfcar()
    A, B, C, D = car.select()
    T, n = s.hold_steps * dt, s.horizon
    big = np.zeros((12, 12))
    big[:8, :8], big[:8, 8:] = A * T, B * T
    e = expm(big)
    Ad, Bd = e[:8, :8], e[:8, 8:]
    Bu, Br = Bd[:, list(lm.FORCE)], Bd[:, list(lm.ROAD)]
    Cz, Dzu = C[list(_Z)], D[np.ix_(list(_Z), list(lm.FORCE))]
    Dzr = D[np.ix_(list(_Z), list(lm.ROAD))]
    W = np.diag([s.heave_weight, s.pitch_weight, s.travel_weight, s.travel_weight,
                 s.tyre_weight, s.tyre_weight])
    Q, S = Cz.T @ W @ Cz, Cz.T @ W @ Dzu
    R = Dzu.T @ W @ Dzu + s.force_weight * np.eye(2)
    P = solve_discrete_are(Ad, Bu, Q, R, s=S)
    Phi, Gam, Psi = _stack(Ad, Bu, Br, n)
    nu, nv = 2 * n, 2 * n + 4
    H = np.zeros((nv, nv))
    Fx, Fr = np.zeros((nv, 8)), np.zeros((nv, nu))
    for j in range(n):
        Eu = np.zeros((2, nu))
        Eu[:, 2 * j:2 * j + 2] = np.eye(2)
        Zu = Cz @ Gam[j] + Dzu @ Eu                  # z_j = Zx x0 + Zu U + Zr R
        Zx, Zr = Cz @ Phi[j], Cz @ Psi[j] + Dzr @ Eu
        H[:nu, :nu] += 2.0 * (Zu.T @ W @ Zu + s.force_weight * Eu.T @ Eu)
        Fx[:nu] += 2.0 * Zu.T @ W @ Zx
        Fr[:nu] += 2.0 * Zu.T @ W @ Zr
    H[:nu, :nu] += 2.0 * Gam[n].T @ P @ Gam[n]
    Fx[:nu] += 2.0 * Gam[n].T @ P @ Phi[n]
    Fr[:nu] += 2.0 * Gam[n].T @ P @ Psi[n]
    H[nu:, nu:] = 2.0 * s.slack_weight * np.eye(4)   # quadratic slack cost
    p = VehicleParams()
    static = np.asarray(p.static_tyre_load, dtype=float)
    rows, bx, br, lo, hi = [], [], [], [], []
    for j in range(CONSTRAINT_STRIDE, n + 1, CONSTRAINT_STRIDE):
        Er = np.zeros((2, nu))
        Er[:, 2 * (j - 1):2 * j] = np.eye(2)   # the road of the step into x_j ...
        for group, (out_rows, scale) in enumerate(((_TRAVEL, np.full(2, s.travel_limit)),
                                                   (_TYRE, s.tyre_load_ratio * static))):
            Co = C[list(out_rows)] / scale[:, None]
            Do = D[np.ix_(list(out_rows), list(lm.ROAD))] / scale[:, None]
            gu = Co @ Gam[j]
            gx, gr = Co @ Phi[j], Co @ Psi[j] + Do @ Er   # ... and its tyre deflection
            for c in range(2):
                slack = np.zeros(4)
                slack[2 * group + c] = 1.0
                for sign in (1.0, -1.0):     # sign y - s <= 1
                    rows.append(np.concatenate([sign * gu[c], -slack]))
                    bx.append(sign * gx[c])
                    br.append(sign * gr[c])
                    lo.append(-np.inf)
                    hi.append(1.0)
    # the QP's force variables are U / force_limit (in [-1, 1]): OSQP's tolerances are
    # absolute, and forces in N against costs of 1e-5 per N^2 would stop it at once
    scale = np.concatenate([np.full(nu, s.force_limit), np.ones(4)])
    H = H * np.outer(scale, scale)
    Fx, Fr = Fx * scale[:, None], Fr * scale[:, None]
    Abox = np.eye(nv)
    lo_box = np.concatenate([np.full(nu, -1.0), np.zeros(4)])
    hi_box = np.concatenate([np.full(nu, 1.0), np.full(4, np.inf)])
    Aqp = np.vstack([Abox, np.array(rows) * scale[None, :]])
    zeros = np.zeros((nv, 8)), np.zeros((nv, nu))
    return {'P': H, 'Fx': Fx, 'Fr': Fr, 'A': Aqp, 'bx': np.vstack([zeros[0], np.array(bx)]),
            'br': np.vstack([zeros[1], np.array(br)]),
            'l0': np.concatenate([lo_box, lo]), 'u0': np.concatenate([hi_box, hi]),
            'slack_linear': s.slack_weight, 'nu': nu, 'Ad': Ad, 'Bu': Bu, 'Br': Br}


class PreviewMPC:
    """The preview MPC of the module docstring (one vehicle).

    Attributes after a run: `solves`, `solve_iterations` (OSQP iterations per solve),
    `last_status` (OSQP's status string of the newest solve), `slack` (the newest
    solve's four slacks: travel front, rear, tyre load front, rear), `prediction` (its
    soft rows ``+-y / limit`` on the linear prediction) and `allowed` (1 + their slack).
    """

    def __init__(self, settings: MPCSettings, sensor_sigma=(1e-3,) * 2 + (1e-2,) * 2
                 + (1e-4,) * 2 + (1e-3,) * 2):
        self.settings = settings
        self.force_limit = settings.force_limit
        self.sensor_sigma = tuple(sensor_sigma)
        import osqp  # noqa: F401 - refused here, with the factory's one line, when missing
        import scipy  # noqa: F401
        self._dt = None
        self.reset()

    def reset(self) -> None:
        """Forget the estimate, the preview buffer, the held force and the warm start."""
        self._dt = None

    def _build(self, dt: float) -> None:
        import osqp
        from scipy import sparse

        s = self.settings
        self._dt = dt
        self.qp = build_qp(s, dt)
        self.estimator = RoadEstimator(dt, s.speed, s.road_gq, self.sensor_sigma)
        self.front = FrontRoadPreview(dt, s.speed, s.wheelbase)
        n = s.horizon
        self._steps = np.arange(n) * s.hold_steps          # plant steps of the horizon
        q0 = np.concatenate([np.zeros(2 * n), np.full(4, s.slack_weight)])
        self._q_slack = q0[2 * n:]
        self.solver = osqp.OSQP()
        self.solver.setup(sparse.csc_matrix(np.triu(self.qp['P'])), q0,
                          sparse.csc_matrix(self.qp['A']), self.qp['l0'], self.qp['u0'],
                          **OSQP_SETTINGS)
        self.u = np.zeros(2)
        self.u_prev = np.zeros(2)
        self.solves = 0
        self.solve_iterations = []
        self.last_status = None
        self.prediction = None

    def road_horizon(self, z0_now: np.ndarray) -> np.ndarray:
        """R (2N,): [front, rear] road over the horizon, front estimate held, rear from
        the preview (or held, ``preview: false``)."""
        n = self.settings.horizon
        R = np.empty((n, 2))
        R[:, 0] = z0_now[0]
        R[:, 1] = self.front.rear(self._steps) if self.settings.preview else z0_now[1]
        return R.reshape(-1)

    def solve(self, x0: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The QP at state `x0` (8,) and road `R` (2N,): the first force pair."""
        qp, nu = self.qp, self.qp['nu']
        q = np.concatenate([qp['Fx'][:nu] @ x0 + qp['Fr'][:nu] @ R, self._q_slack])
        shift = qp['bx'] @ x0 + qp['br'] @ R
        self.solver.update(q=q, l=qp['l0'] - shift, u=qp['u0'] - shift)
        res = self.solver.solve(raise_error=False)
        self.solves += 1
        self.solve_iterations.append(int(res.info.iter))
        self.last_status = res.info.status
        if res.x is None or not np.all(np.isfinite(res.x)):
            return self.u                      # no answer: keep the held force
        nv = nu + 4
        self.slack = res.x[nu:].copy()
        soft = qp['A'][nv:]
        self.prediction = soft[:, :nu] @ res.x[:nu] + shift[nv:]   # U scaled in A
        self.allowed = 1.0 - soft[:, nu:] @ self.slack
        return np.clip(res.x[:2] * self.force_limit, -self.force_limit, self.force_limit)

    def update(self, t: float, meas: Measurement, dt: float) -> np.ndarray:
        """Force [N] answering the sample `meas` at `t`: a new solve every hold_steps."""
        m = pack_measurement(meas)
        if m.ndim != 1:
            raise ValueError('mpc: one vehicle per controller (a batch of measurements '
                             f'has shape {m.shape})')
        if self._dt != dt:
            self._build(dt)
        xi = self.estimator.update(m, self.u_prev)
        self.front.push(xi[8])
        k = int(round(t / dt))
        if k % self.settings.hold_steps == 0:
            self.u = self.solve(xi[:8], self.road_horizon(xi[8:10]))
        u = self.u.copy()
        self.estimator.predict(u)
        self.u_prev = u
        return u


def sensor_sigma(velocity, acceleration, deflection, deflection_rate):
    """The (8,) noise std of `linear_model.SENSORS` from one value per kind."""
    return tuple(float(v) for v in np.repeat([velocity, acceleration, deflection,
                                              deflection_rate], 2))

