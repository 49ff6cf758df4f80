"""What every controller core shares: its input, saturation and interface.

A controller maps one plant sample to the actuator forces ``u = [u1, u2]``
[N] of the front and rear corners.  Both loops share one code path: every
array below has a leading axis of length 2 (front, rear) and may carry a
trailing batch axis, so N vehicles are controlled in one call.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np

from halfcar_plant.parameters import ParamSpec


CONTROLLER_NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('sample_time', 1.0e-3, 'controller sample time dt [s] passed to update(); '
              'must be 1 / plant_node.rate_hz', low=5.0e-5, high=1.0e-2),
)
"""Node-only parameters of every controller node (the embedded graph passes the plant's dt)."""


class Measurement(NamedTuple):
    """One sample of the plant as the controller sees it (SPEC section 2).

    Each field has shape (2,) or (2, N): ``[front, rear]``.
    """

    corner_pos: Any
    """body corner heights z1, z2 [m] (``body/corners`` position)"""
    corner_vel: Any
    """body corner velocities [m/s]: the measured output y"""
    corner_acc: Any
    """body corner accelerations [m/s^2] (``body/corners`` effort)"""
    deflection: Any
    """suspension deflections z1 - zf, z2 - zr [m] (``suspension/deflection``)"""
    deflection_rate: Any
    """their rates [m/s]"""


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


class PassiveController:
    """No actuation: u = 0, the passive car (and the plant's fail-safe)."""

    def __init__(self, force_limit: float = 2500.0):
        self.force_limit = float(force_limit)

    def reset(self) -> None:
        """Nothing to reset."""

    def update(self, t, meas: Measurement, dt) -> np.ndarray:
        """Zero force of the shape of the measurement."""
        return np.zeros_like(np.asarray(meas.corner_vel, dtype=float))
