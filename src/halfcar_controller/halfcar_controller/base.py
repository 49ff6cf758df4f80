"""What every controller core shares: its input, saturation and interface.

A controller maps one plant sample to the actuator forces ``u = [u1, u2]``
[N] of the front and rear corners.  Both loops share one code path: every
array below has a leading axis of length 2 (front, rear) and may carry a
trailing batch axis, so N vehicles are controlled in one call.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from halfcar_plant.jit import kernel
from halfcar_plant.parameters import ParamSpec
from halfcar_plant.rundata import Measurement


CONTROLLER_NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('sample_time', 1.0e-3, 'controller sample time dt [s] passed to update(); '
              'must be 1 / plant_node.rate_hz', low=5.0e-5, high=1.0e-2),
)
"""Node-only parameters of every controller node (the embedded graph passes the plant's dt)."""


def saturate(u, limit):
    """Clamp `u` elementwise to ``[-limit, limit]``."""
    return np.clip(u, -limit, limit)


class Controller(Protocol):
    """Interface of every controller core.

    ``update`` returns the saturated force and must keep, as its own state,
    the force it actually commanded (observers are fed that, not the
    unsaturated demand).
    """

    force_limit: float

    def reset(self) -> None:
        """Return to the initial state (integrators, observers, adaptation)."""

    def update(self, t: float, meas: Measurement, dt: float) -> np.ndarray:
        """Force [N] answering the sample `meas` taken at time `t` [s]."""


MEASUREMENT_SIZE = 10
"""Length of the flat measurement vector of the kernels: the five pairs of `Measurement`
in order (``[z1, z2, y1, y2, z1'', z2'', d1, d2, d1', d2']``), i.e. elements 2..11 of
`halfcar_plant.model.outputs_into`."""


def pack_measurement(meas: Measurement) -> np.ndarray:
    """`meas` as the kernels' flat vector: (10,) or, for a batch, (N, 10)."""
    m = np.concatenate([np.asarray(f, dtype=float) for f in meas])
    return m if m.ndim == 1 else np.ascontiguousarray(m.T)


@kernel(nrt=False)
def clamp(v, limit):
    """`v` clamped to ``[-limit, limit]`` (a float)."""
    return min(max(v, -limit), limit)


class KernelController:
    """A controller whose law is a compiled kernel ``step(p, s, m, dt, u)``.

    `p` is a float64 parameter vector built per sample time (`params`), `s`
    the state vector (mutated in place; ``s[0] == 0`` asks the kernel to
    initialise), `m` the flat measurement and `u` the output pair.  Batched
    measurements (2, N) keep one state row per vehicle.  Subclasses set `KIND`
    (the graph loop's dispatch code) and `step`, and implement `params` and
    `state_size`.
    """

    KIND = -1
    step = None
    reset_on_new_dt = True

    def reset(self) -> None:
        """Return to the initial state (the kernel initialises on its next step)."""
        if getattr(self, '_S', None) is not None:
            self._S[:, 0] = 0.0

    def kernel_args(self, dt: float):
        """``(KIND, p, s)`` for a compiled loop at sample time `dt`; `s` is this one's state."""
        self._prepare(dt, 1)
        return self.KIND, self._p, self._S[0]

    def _prepare(self, dt: float, n: int) -> None:
        if getattr(self, '_dt', None) != dt:
            self._p = self.params(dt)
            self._dt = dt
            if self.reset_on_new_dt:
                self.reset()
        if getattr(self, '_S', None) is None or self._S.shape[0] != n:
            self._S = np.zeros((n, self.state_size(dt)))
            self._views()

    def _pair(self, i: int):
        """View of the state pair at ``s[i:i + 2]``: shape (2,) or (2, N)."""
        v = self._S[:, i:i + 2]
        return v[0] if v.shape[0] == 1 else v.T

    def _views(self) -> None:
        """Bind the public state attributes to views of the state rows."""

    def update(self, t, meas: Measurement, dt) -> np.ndarray:
        """Saturated force [N], shape of ``meas.corner_vel``."""
        m = pack_measurement(meas)
        if m.shape[-1] != MEASUREMENT_SIZE:
            raise ValueError(f'measurement has {m.shape[-1]} values: expected five [front, rear] '
                             'pairs (corner_pos, corner_vel, corner_acc, deflection, '
                             'deflection_rate)')
        if m.ndim == 1:
            self._prepare(dt, 1)
            u = np.empty(2)
            self.step(self._p, self._S[0], m, dt, u)
            return u
        n = m.shape[0]
        self._prepare(dt, n)
        u = np.empty((n, 2))
        for j in range(n):
            self.step(self._p, self._S[j], m[j], dt, u[j])
        return u.T.copy()


class PassiveController:
    """No actuation: u = 0, the passive car (and the plant's fail-safe)."""

    def __init__(self, force_limit: float = 2500.0):
        self.force_limit = float(force_limit)

    def reset(self) -> None:
        """Nothing to reset."""

    def kernel_args(self, dt: float):
        """``(KIND, p, s)`` of the compiled loop: kind 0 applies u = 0."""
        return 0, np.zeros(1), np.zeros(1)

    def update(self, t, meas: Measurement, dt) -> np.ndarray:
        """Zero force of the shape of the measurement."""
        return np.zeros_like(np.asarray(meas.corner_vel, dtype=float))
