"""A discrete linear controller in state-space form: the one kernel of LQR, LQG and H-inf.

Per sample, ``m`` the measurement vector (10,) of `base.MEASUREMENT_SIZE`:

    u = sat(C x + D m),      x <- A x + B m + E u

``x`` is the controller's own state (an observer, a dynamic compensator; empty for a
static gain), ``sat`` clamps each force to ``|u| <= force_limit``.  The saturated ``u``
is fed back through ``E``: an observer-based controller tells its observer the force
that was actually applied (the ESO rule of SPEC section 8), which is its anti-windup.
The matrices are discrete at the loop's sample time ``dt``; they come from a design
function ``design(dt) -> (A, B, C, D, E)`` called once per sample time (so the design,
python-control included, runs when the controller is built, never per step).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from halfcar_plant.jit import kernel

from halfcar_controller.base import MEASUREMENT_SIZE, KernelController

_HEAD = 2
"""Parameter vector head: [n (controller states), force_limit]."""


@kernel(nrt=False)
def statespace_step(p, s, m, dt, u):
    """One update of ``u = sat(C x + D m), x <- A x + B m + E u`` for one vehicle.

    p = [n, force_limit, A (n x n), B (n x 10), E (n x 2), C (2 x n), D (2 x 10)],
    row-major; s = [initialised, u1, u2, x (n), work (n)].  Allocates nothing.
    """
    n = int(p[0])
    lim = p[1]
    ny = m.shape[0]
    ia = _HEAD
    ib = ia + n * n
    ie = ib + n * ny
    ic = ie + n * 2
    id_ = ic + 2 * n
    if s[0] == 0.0:
        s[0] = 1.0
        for j in range(2 + 2 * n):
            s[1 + j] = 0.0
    x0 = 3
    w0 = 3 + n
    for i in range(2):
        v = 0.0
        for j in range(n):
            v += p[ic + i * n + j] * s[x0 + j]
        for j in range(ny):
            v += p[id_ + i * ny + j] * m[j]
        v = min(max(v, -lim), lim)
        u[i] = v
        s[1 + i] = v
    for r in range(n):
        v = 0.0
        for j in range(n):
            v += p[ia + r * n + j] * s[x0 + j]
        for j in range(ny):
            v += p[ib + r * ny + j] * m[j]
        v += p[ie + r * 2] * u[0] + p[ie + r * 2 + 1] * u[1]
        s[w0 + r] = v
    for r in range(n):
        s[x0 + r] = s[w0 + r]


def pack_statespace(A, B, C, D, E, force_limit: float) -> np.ndarray:
    """The kernel's parameter vector of `statespace_step`; shapes checked."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = 0 if A.size == 0 else A.shape[0]
    shapes = {'A': (n, n), 'B': (n, MEASUREMENT_SIZE), 'E': (n, 2), 'C': (2, n),
              'D': (2, MEASUREMENT_SIZE)}
    mats = {}
    for name, M in (('A', A), ('B', B), ('E', E), ('C', C), ('D', D)):
        M = np.asarray(M, dtype=float).reshape(shapes[name]) if np.size(M) == 0 else \
            np.asarray(M, dtype=float)
        if M.shape != shapes[name]:
            raise ValueError(f'state-space controller: {name} has shape {M.shape}, expected '
                             f'{shapes[name]} (n = {n} states, 10 measurements, 2 forces)')
        if not np.isfinite(M).all():
            raise ValueError(f'state-space controller: {name} has non-finite entries')
        mats[name] = M
    return np.concatenate([[float(n), float(force_limit)],
                           *(mats[k].reshape(-1) for k in ('A', 'B', 'E', 'C', 'D'))])


Design = Callable[[float], tuple]
"""``design(dt) -> (A, B, C, D, E)``: the discrete matrices at sample time dt [s]."""


class StateSpaceController(KernelController):
    """A linear controller of the measurement, run by `statespace_step`.

    Parameters
    ----------
    design : callable ``design(dt) -> (A, B, C, D, E)``
        The discrete matrices at sample time `dt` [s]: ``A`` (n, n), ``B`` (n, 10),
        ``C`` (2, n), ``D`` (2, 10), ``E`` (n, 2); n may be 0 (a static gain).
    force_limit : float
        |u| limit [N].
    name : str
        What the controller is (LQR, LQG, ...), for messages.
    """

    KIND = 4
    step = staticmethod(statespace_step)

    def __init__(self, design: Design, force_limit: float = 2500.0, name: str = 'state-space'):
        self.design = design
        self.force_limit = float(force_limit)
        self.name = name
        self.matrices = None
        self._S = None
        self.reset()

    def params(self, dt: float) -> np.ndarray:
        """The kernel's parameter vector at sample time `dt` (the design runs here, once)."""
        self.matrices = tuple(np.asarray(M, dtype=float) for M in self.design(dt))
        A, B, C, D, E = self.matrices
        self._n = 0 if np.size(A) == 0 else np.shape(A)[0]
        return pack_statespace(A, B, C, D, E, self.force_limit)

    def state_size(self, dt: float) -> int:
        """Length of the state vector (see `statespace_step`)."""
        return 3 + 2 * self._n

    def _views(self) -> None:
        self.u = self._pair(1)
        n = self._n
        v = self._S[:, 3:3 + n]
        self.x = v[0] if v.shape[0] == 1 else v.T

    def reset(self) -> None:
        """Zero the controller state and the last command."""
        super().reset()
        if self._S is None:
            self.u = None
            self.x = None
