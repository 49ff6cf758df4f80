"""Many samples at once: N roads side by side (`stack_roads`), or one road at many times.

Both work with any object that has ``sample(t) -> (z, z_rate)``; neither knows
the road kinds or their parameters (that is factory.py).
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ['StackedRoad', 'stack_roads', 'sample_series']


class StackedRoad:
    """N roads side by side, for batched simulations.

    Parameters
    ----------
    roads : sequence of road objects
        Each with ``sample(t) -> (z, z_rate)`` of shape (2,); roads that
        also have ``values(t)`` (all of this package's) are sampled without
        building 2 N small arrays.
    """

    profile = 'stacked'

    def __init__(self, roads: Sequence[Any]):
        self.roads = tuple(roads)
        if not self.roads:
            raise ValueError('stack_roads needs at least one road')
        self._values = [getattr(road, 'values', None) for road in self.roads]
        if any(v is None for v in self._values):
            self._values = None

    def __len__(self) -> int:
        return len(self.roads)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Heights and rates of every road at time `t` [s].

        Returns
        -------
        z : ndarray, shape (2, N)
            Row 0 front, row 1 rear road heights [m]; column j is road j.
        z_rate : ndarray, shape (2, N)
            Their rates [m/s].
        """
        if self._values is not None:
            out = np.array([values(t) for values in self._values]).T.copy()  # (4, N)
            return out[:2], out[2:]
        pairs = [road.sample(t) for road in self.roads]
        z = np.stack([p[0] for p in pairs], axis=1)
        r = np.stack([p[1] for p in pairs], axis=1)
        return z, r


def stack_roads(roads: Iterable[Any]) -> StackedRoad:
    """Stack roads for a batched simulation; ``sample(t)`` gives shape (2, N).

    Parameters
    ----------
    roads : iterable of road objects
        N >= 1 roads, e.g. one `RandomRoad` per seed.

    Returns
    -------
    StackedRoad
    """
    return StackedRoad(list(roads))


def sample_series(road: Any, t) -> tuple[np.ndarray, np.ndarray]:
    """Sample a road at increasing times `t`, for figures and tests.

    Parameters
    ----------
    road : road object
    t : array_like, shape (n,)
        Times [s], non-decreasing.

    Returns
    -------
    z : ndarray, shape (n, 2)
        ``[front, rear]`` heights [m], one row per time.
    z_rate : ndarray, shape (n, 2)
        Their rates [m/s].
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    z = np.empty((t.size, 2))
    r = np.empty((t.size, 2))
    sample = road.sample
    for i, ti in enumerate(t.tolist()):
        z[i], r[i] = sample(ti)
    return z, r
