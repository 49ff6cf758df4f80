"""What every road shares: the sampling methods built on `values`, and the field checks.

A road is any object with ``values(t) -> (z01, z02, dz01/dt, dz02/dt)``
(floats [m, m, m/s, m/s] at time `t` [s]); `Road` turns that one method into
``sample(t)`` (two arrays of shape (2,), ``[front, rear]``) and
``sample_block(k0, n, dt)`` (rows of the four values, one per step).

`check_fields` is how a road validates its constructor arguments: each field
with its rule (`positive`, `finite`, `non_negative`, `count`), checked in the
order given, replaced by its normalised value, or a `ValueError` that names the
field, its value and what was expected.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

__all__ = ['Road', 'block_out', 'check_fields', 'positive', 'finite', 'non_negative', 'count']

Rule = Callable[[str, Any], Any]
"""A field check: ``rule(name, value)`` returns the normalised value or raises ValueError."""


def finite(name: str, value: float) -> float:
    """`value` as a float, or ValueError unless finite."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value!r}: expected a finite number')
    return value


def positive(name: str, value: float) -> float:
    """`value` as a float, or ValueError unless finite and > 0."""
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} = {value!r}: expected a finite number > 0')
    return value


def non_negative(name: str, value: float) -> float:
    """`value` as a float, or ValueError unless finite and >= 0."""
    value = finite(name, value)
    if value < 0.0:
        raise ValueError(f'{name} = {value!r}: expected >= 0')
    return value


def count(minimum: int) -> Rule:
    """The rule "an integer >= `minimum`" (a bool is not one; 3.0 passes as 3)."""
    def rule(name: str, value: Any) -> int:
        if isinstance(value, bool) or int(value) != value or value < minimum:
            raise ValueError(f'{name} = {value!r}: expected an integer >= {minimum}')
        return int(value)
    return rule


def check_fields(road: Any, **rules: Rule) -> None:
    """Replace each named attribute of `road` by ``rule(name, value)``, in the order given.

    Works on frozen dataclasses too (it sets with ``object.__setattr__``).  The
    first field that breaks its rule raises its ValueError; later ones are not
    looked at.
    """
    for name, rule in rules.items():
        object.__setattr__(road, name, rule(name, getattr(road, name)))


def block_out(out: np.ndarray | None, n: int) -> np.ndarray:
    """Where `Road.sample_block` writes `n` rows: `out`, checked, or a new array (n, 4)."""
    if out is None:
        return np.empty((n, 4))
    if out.shape != (n, 4) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f'sample_block: out has shape {out.shape} and dtype {out.dtype}: '
                         f'expected a C-contiguous float64 array of shape ({n}, 4)')
    return out


class Road:
    """What every road offers: `sample` builds the arrays from the subclass's `values`."""

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Road heights and rates under ``[front, rear]`` at time `t` [s].

        Returns
        -------
        z : ndarray, shape (2,)
            z01, z02 [m].
        z_rate : ndarray, shape (2,)
            dz01/dt, dz02/dt [m/s].
        """
        zf, zr, rf, rr = self.values(t)
        return np.array([zf, zr]), np.array([rf, rr])

    def sample_block(self, k0: int, n: int, dt: float, out: np.ndarray | None = None
                     ) -> np.ndarray:
        """Samples at t = k dt for k0 <= k < k0 + n, as rows ``(z01, z02, dz01/dt, dz02/dt)``.

        Returns an array (n, 4), `out` if given (C-contiguous, written in place: a batch's
        buffer row, no copy); the values are those of `values` at each t.
        """
        out = block_out(out, n)
        for i in range(n):
            out[i] = self.values((k0 + i) * dt)
        return out
