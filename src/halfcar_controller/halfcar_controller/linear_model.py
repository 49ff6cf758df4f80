"""The half-car linearised at rest, as a continuous state-space model.

Built on `halfcar_plant.model.linearised` (``M q'' + C q' + K q = B u + E z0``)
in the plant's own coordinates, so that a linear design acts on exactly the
state the nonlinear model integrates (derivation: docs/controllers.md,
"The linear model"):

    x' = A x + B w,   o = C x + D w,   w = [u1, u2, z01, z02]

* states `STATES` = `halfcar_plant.model.STATE_NAMES` (zc, theta, zf, zr and rates);
* inputs `INPUTS`: the two actuator forces [N] (`FORCE`) and the two road heights
  [m] (`ROAD`); no road rate, the tyre being a spring without damping;
* outputs `OUTPUTS`: the 16 signals of `model.outputs_into`, in its order, so row i
  is the linearisation of ``out[i]``.  Named subsets: `MEASUREMENT` (rows 2..11,
  the controller kernels' measurement ``m``), `SENSORS` (the ECU's signals of
  SPEC section 2: corner velocities and accelerations, deflections and their
  rates; no heights), `PERFORMANCE` (z''c, theta'', deflections, dynamic tyre loads).

Angles are small: sin(theta) ~ theta and cos(theta) ~ 1; the centripetal term of
the corner accelerations (theta'^2) vanishes at rest.  python-control is imported
on demand only (`LinearHalfCar.ss`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from halfcar_plant.model import OUTPUT_NAMES, STATE_NAMES, VehicleParams, linearised

STATES = STATE_NAMES
INPUTS = ('u1', 'u2', 'z01', 'z02')
FORCE = (0, 1)
"""Input columns of the actuator forces [N], positive pushing body up and wheel down."""
ROAD = (2, 3)
"""Input columns of the road heights under the front and rear wheel [m]."""

OUTPUTS = OUTPUT_NAMES[:2] + tuple(f'{name}[{corner}]' for name in OUTPUT_NAMES[2:]
                                   for corner in ('front', 'rear'))
"""Output rows: the flat layout of `halfcar_plant.model.outputs_into` (16)."""
MEASUREMENT = tuple(range(2, 12))
"""Rows of the controllers' measurement vector ``m = out[2:12]`` (base.MEASUREMENT_SIZE)."""
SENSORS = tuple(range(4, 12))
"""Rows an ECU measures (SPEC section 2): corner velocities and accelerations, deflections
and their rates.  Not the corner heights (inertial positions) nor anything of the road."""
PERFORMANCE = (0, 1, 8, 9, 14, 15)
"""Rows of the performance outputs: heave and pitch acceleration, front and rear
deflection, front and rear dynamic tyre load."""


@dataclass(frozen=True)
class LinearHalfCar:
    """Continuous state-space matrices of the half-car at rest (module docstring).

    `A` (8, 8), `B` (8, 4), `C` (16, 8), `D` (16, 4): states `STATES`,
    inputs `INPUTS`, outputs `OUTPUTS`, SI units throughout.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def select(self, inputs=None, outputs=None):
        """``(A, B, C, D)`` restricted to the input columns and output rows given
        (sequences of indices; None keeps all)."""
        cols = list(range(len(INPUTS))) if inputs is None else list(inputs)
        rows = list(range(len(OUTPUTS))) if outputs is None else list(outputs)
        return (self.A.copy(), self.B[:, cols].copy(), self.C[rows].copy(),
                self.D[np.ix_(rows, cols)].copy())

    def ss(self, inputs=None, outputs=None):
        """A python-control ``StateSpace`` of `select` (continuous), with signal names."""
        import control

        cols = list(range(len(INPUTS))) if inputs is None else list(inputs)
        rows = list(range(len(OUTPUTS))) if outputs is None else list(outputs)
        return control.ss(*self.select(cols, rows), states=list(STATES),
                          inputs=[INPUTS[i] for i in cols], outputs=[OUTPUTS[i] for i in rows])


def linear_halfcar(p: VehicleParams | None = None) -> LinearHalfCar:
    """The half-car of `p` (default: the paper's car) linearised at rest."""
    p = VehicleParams() if p is None else p
    a, b = float(p.a), float(p.b)
    Mm, Cd, K = linearised(p)
    kt = np.array([float(p.kt[0]), float(p.kt[1])])
    # generalised forces of the inputs: u pushes the body up and the wheel down,
    # the road acts on each wheel through its tyre spring
    Bu = np.array([[1.0, 1.0], [a, -b], [-1.0, 0.0], [0.0, -1.0]])
    Ez = np.array([[0.0, 0.0], [0.0, 0.0], [kt[0], 0.0], [0.0, kt[1]]])
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Minv @ K, -Minv @ Cd]])
    B = np.vstack([np.zeros((4, 4)), Minv @ np.hstack([Bu, Ez])])
    # outputs: every row a linear map of (x, w); acc = rows 4..7 of A and B
    corner = np.array([[1.0, a, 0.0, 0.0], [1.0, -b, 0.0, 0.0]])   # z1, z2 of q
    defl = np.array([[1.0, a, -1.0, 0.0], [1.0, -b, 0.0, -1.0]])    # d_f, d_r of q
    z4 = np.zeros((2, 4))
    Aacc, Bacc = A[4:], B[4:]
    C = np.vstack([
        Aacc[0:2],                                   # zc'', theta''
        np.hstack([corner, z4]),                     # z1, z2
        np.hstack([z4, corner]),                     # z1', z2'
        corner @ Aacc,                               # z1'', z2''
        np.hstack([defl, z4]),                       # d_f, d_r
        np.hstack([z4, defl]),                       # d_f', d_r'
        np.hstack([np.eye(4)[2:4], z4]),             # zf - z01, zr - z02 (road in D)
        -kt[:, None] * np.hstack([np.eye(4)[2:4], z4]),   # -kt (zw - z0)
    ])
    D = np.zeros((len(OUTPUTS), len(INPUTS)))
    D[0:2] = Bacc[0:2]
    D[6:8] = corner @ Bacc
    D[12, 2], D[13, 3] = -1.0, -1.0
    D[14, 2], D[15, 3] = kt[0], kt[1]
    return LinearHalfCar(A, B, C, D)


def state_from_measurement(p: VehicleParams | None = None) -> np.ndarray:
    """T (8, 10) with ``x = T m`` to first order: the plant state from the measurement
    vector ``m`` (`MEASUREMENT`), through the corner heights and velocities and the
    deflections and their rates.  Exact inverse of ``C[MEASUREMENT]`` on the states it
    uses: ``T @ C[MEASUREMENT] = I``."""
    p = VehicleParams() if p is None else p
    a, b = float(p.a), float(p.b)
    L = a + b
    T = np.zeros((8, 10))
    body = np.array([[b / L, a / L], [1.0 / L, -1.0 / L]])   # (zc, theta) of (z1, z2)
    T[0:2, 0:2] = body                 # zc, theta from z1, z2
    T[2, 0], T[2, 6] = 1.0, -1.0       # zf = z1 - d_f
    T[3, 1], T[3, 7] = 1.0, -1.0       # zr = z2 - d_r
    T[4:6, 2:4] = body                 # rates from z1', z2'
    T[6, 2], T[6, 8] = 1.0, -1.0       # zf' = z1' - d_f'
    T[7, 3], T[7, 9] = 1.0, -1.0       # zr' = z2' - d_r'
    return T
