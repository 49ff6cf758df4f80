"""A road replayed from recorded samples: `TabulatedRoad` (a bag's ``road/profile``).

``halfcar replay`` drives the plant with the road a bag recorded, whatever road
kind produced it: the recorded samples, held between their stamps.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from road_profile.base import Road

__all__ = ['TabulatedRoad']


class TabulatedRoad(Road):
    """A road replayed from recorded samples (a bag's ``road/profile``).

    ``sample(t)`` returns the recorded sample whose stamp equals `t` within
    1e-9 s; between stamps, the previous sample (a zero-order hold); before
    the first stamp, the first sample; after the last, the last.

    Parameters
    ----------
    t : array_like, shape (n,)
        Stamps [s], non-decreasing, finite, n >= 1 (for repeated stamps the
        last sample wins).
    z : array_like, shape (n, 2)
        Road heights ``[front, rear]`` [m].
    z_rate : array_like, shape (n, 2)
        Their rates [m/s].
    """

    profile = 'tabulated'
    tolerance = 1.0e-9
    """stamps within this many seconds are the same [s]"""

    def __init__(self, t, z, z_rate):
        t = np.array(t, dtype=float).reshape(-1)
        z = np.array(z, dtype=float)
        z_rate = np.array(z_rate, dtype=float)
        n = t.size
        if n == 0:
            raise ValueError('TabulatedRoad needs at least one sample')
        if z.shape != (n, 2) or z_rate.shape != (n, 2):
            raise ValueError(f'TabulatedRoad: t has shape ({n},), so z and z_rate must have '
                             f'shape ({n}, 2); got {z.shape} and {z_rate.shape}')
        if not (np.isfinite(t).all() and np.isfinite(z).all() and np.isfinite(z_rate).all()):
            raise ValueError('TabulatedRoad: non-finite value in t, z or z_rate')
        if n > 1 and np.any(np.diff(t) < 0.0):
            raise ValueError('TabulatedRoad: stamps t must be non-decreasing')
        for a in (t, z, z_rate):
            a.setflags(write=False)
        self.t, self.z, self.z_rate = t, z, z_rate
        self._times = t.tolist()
        self._rows = [tuple(row) for row in np.hstack([z, z_rate]).tolist()]
        self._i = 0

    def __len__(self) -> int:
        return len(self._times)

    def index(self, t: float) -> int:
        """Index of the sample `sample(t)` returns."""
        times = self._times
        tt = t + self.tolerance
        i = self._i
        # fast path: non-decreasing calls move the cursor by zero or one
        if times[i] <= tt and (i + 1 == len(times) or times[i + 1] > tt):
            return i
        if i + 2 <= len(times) and times[i + 1] <= tt and (
                i + 2 == len(times) or times[i + 2] > tt):
            self._i = i + 1
            return i + 1
        i = max(bisect_right(times, tt) - 1, 0)
        self._i = i
        return i

    def values(self, t: float) -> tuple[float, float, float, float]:
        """Floats ``(z01, z02, dz01/dt, dz02/dt)`` [m, m, m/s, m/s] at `t` [s], as `sample`."""
        return self._rows[self.index(t)]

