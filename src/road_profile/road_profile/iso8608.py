"""ISO 8608 random roads: the class table, its PSD, and `RandomRoad` (ROS-free core).

ISO 8608 grades a road by the displacement PSD Gd(n0) at n0 = 0.1 cycle/m,
classes A (smoothest) to H, each 4x the previous.  `RandomRoad` (eq. 36 of the
paper) generates a road of a class as filtered white noise, an
Ornstein-Uhlenbeck process in space with corner n00 = 0.011 cycle/m, on the
grid s_j = j ds, linear between grid points; the grid kernels (`ou_extend`,
`grid_locate`, `grid_values`, `grid_block`) generate it and sample it under
both wheels.  The choices the paper leaves open are in docs/roads.md.
"""

from __future__ import annotations

import math

import numpy as np

from halfcar_plant.jit import kernel
from road_profile.base import Road, block_out, check_fields, count, non_negative, positive
from road_profile.first_blocks import FIRST_BLOCKS
from road_profile.grid import grid_block, grid_locate, grid_values

__all__ = ['ISO_CLASSES', 'N0', 'N00', 'RandomRoad', 'iso8608_gd', 'iso8608_band',
           'iso8608_psd', 'random_road_variance']

ISO_CLASSES: tuple[str, ...] = ('A', 'B', 'C', 'D', 'E', 'F', 'G', 'H')
"""ISO 8608 road classes, smoothest first."""

N0 = 0.1
"""ISO 8608 reference spatial frequency n0 [cycle/m]."""

N00 = 0.011
"""Low-frequency corner n00 of the filtered-white-noise road [cycle/m] (the paper's f0)."""

_GD_A = 16.0e-6
"""Geometric-mean Gd(n0) of class A [m^3] (n-convention); each class is 4x the previous."""

def _class_index(iso_class: str) -> int:
    try:
        return ISO_CLASSES.index(iso_class)
    except ValueError:
        raise ValueError(f'iso_class = {iso_class!r}: expected one of '
                         f'{", ".join(ISO_CLASSES)}') from None


def _iso_class(name: str, value) -> str:
    """`value` as a class name, or ValueError naming the classes (the `check_fields` rule)."""
    value = str(value)
    _class_index(value)
    return value


def iso8608_gd(iso_class: str) -> float:
    """Geometric-mean displacement PSD Gd(n0) of an ISO 8608 class.

    Parameters
    ----------
    iso_class : str
        ``'A'`` to ``'H'``.

    Returns
    -------
    float
        Gd(n0) [m^3] at n0 = 0.1 cycle/m, one-sided, n-convention
        (class D: 1024e-6 m^3, which is 64e-6 m^3 in the Omega-convention).
    """
    return _GD_A * 4.0 ** _class_index(iso_class)


def iso8608_band(iso_class: str) -> tuple[float, float, float]:
    """Lower limit, geometric mean and upper limit of Gd(n0) of a class.

    Parameters
    ----------
    iso_class : str
        ``'A'`` to ``'H'``.

    Returns
    -------
    tuple of three floats
        ``(lower, mean, upper)`` Gd(n0) [m^3], n-convention, one-sided;
        the limits are a factor 2 below and above the mean.

    Notes
    -----
    ISO 8608 leaves the lower limit of class A and the upper limit of class H
    open; the factor-2 values returned for them are the symmetric band used
    to check that a generated road is of its nominal class.
    """
    mean = iso8608_gd(iso_class)
    return 0.5 * mean, mean, 2.0 * mean


def iso8608_psd(n, iso_class: str, n00: float | None = None) -> np.ndarray:
    """Displacement PSD of a class, Gd(n) = Gd(n0) n0^2 / (n^2 + n00^2).

    Parameters
    ----------
    n : float or array_like
        Spatial frequency [cycle/m], > 0.
    iso_class : str
        ``'A'`` to ``'H'``.
    n00 : float, optional
        Low-frequency corner [cycle/m].  None (default) or 0 gives the ISO
        8608 straight line Gd(n0) (n/n0)^-2; `N00` gives the PSD of the
        filtered-white-noise road `RandomRoad` generates.

    Returns
    -------
    ndarray
        One-sided Gd(n) [m^3], the shape of `n`.
    """
    n = np.asarray(n, dtype=float)
    corner = 0.0 if n00 is None else float(n00)
    return iso8608_gd(iso_class) * N0 ** 2 / (n ** 2 + corner ** 2)


def random_road_variance(iso_class: str, n00: float = N00) -> float:
    """Stationary variance of the ISO 8608 filtered-white-noise road.

    The integral of `iso8608_psd` with corner `n00` over 0 < n < inf:
    ``pi n0^2 Gd(n0) / (2 n00)``.

    Parameters
    ----------
    iso_class : str
        ``'A'`` to ``'H'``.
    n00 : float
        Low-frequency corner [cycle/m], > 0.

    Returns
    -------
    float
        Variance of h(s) [m^2] (class D: 1.46e-3 m^2, a standard deviation of 38 mm).
    """
    return math.pi * N0 ** 2 * iso8608_gd(iso_class) / (2.0 * n00)


@kernel(nogil=True)
def ou_extend(buf, n, phi, c, e):
    """Continue the recursion h_{j+1} = phi h_j + c e_j from ``buf[n - 1]`` into buf[n:]."""
    x = buf[n - 1]
    for i in range(e.shape[0]):
        x = phi * x + c * e[i]
        buf[n + i] = x


class RandomRoad(Road):
    """ISO 8608 random road: an Ornstein-Uhlenbeck process in space.

    dh/ds = -2 pi n00 h + 2 pi n0 sqrt(Gd(n0)) w(s), with w white noise of
    unit one-sided PSD, h = 0 at s = 0 and flat road before.  Its one-sided
    PSD is Gd(n0) n0^2 / (n^2 + n00^2) (`iso8608_psd`), the class's
    geometric mean for n >> n00.  The process is generated with its exact
    discretisation on the grid s_j = j ds,

        h_{j+1} = phi h_j + sqrt(var (1 - phi^2)) e_j,   phi = exp(-2 pi n00 ds),

    e_j standard normal from ``numpy.random.default_rng(seed)``, var =
    `random_road_variance`.  Between grid points the profile is linear.

    Parameters
    ----------
    speed : float
        Vehicle speed V [m/s], > 0.
    wheelbase : float
        Axle distance L = a + b [m], >= 0.
    iso_class : str
        ``'A'`` to ``'H'``.
    seed : int
        Seed of the generator, >= 0.
    dt : float
        Sample period of the caller [s]; sets the default grid step.
    ds : float, optional
        Grid step [m]; default ``speed * dt``, so that the front wheel is on
        a grid point at every t = k dt (and the rear too when L/ds is an
        integer) and no interpolation happens there.
    block : int
        Grid points generated at a time; the realisation does not depend on it.

    Notes
    -----
    The rate is V times the slope of the linear segment the wheel is on:
    ``V (h_{j+1} - h_j) / ds`` for s_j <= s < s_{j+1} (right-continuous;
    at a grid point, the slope of the segment ahead, i.e. the mean road
    rate over the coming step).  dh/ds of an OU process is white noise and
    has no pointwise value.

    Times must be non-decreasing, except that a call may go back by up to
    `block` grid steps behind the latest one (``block ds / V`` seconds, 1.024 s
    with the defaults and ds = V dt).  The grid is generated lazily, block by
    block, and points further behind the rear wheel are dropped, so memory
    stays below L/ds + 2 `block` + 3 floats whatever the duration
    (`buffer_len`).  The values at given times do not depend on the call
    pattern, nor on `block`.
    """

    profile = 'random'

    def __init__(self, speed: float = 5.0, wheelbase: float = 3.0, iso_class: str = 'D',
                 seed: int = 1, dt: float = 1.0e-3, ds: float | None = None,
                 block: int = 1024):
        self.speed, self.wheelbase, self.iso_class, self.seed = speed, wheelbase, iso_class, seed
        check_fields(self, speed=positive, wheelbase=non_negative, iso_class=_iso_class,
                     seed=count(0))
        self.gd_n0 = iso8608_gd(self.iso_class)
        self.ds = self.speed * positive('dt', dt) if ds is None else positive('ds', ds)
        self.block = count(1)('block', block)
        self.variance = random_road_variance(self.iso_class)
        """stationary variance of h [m^2]"""
        self.phi = math.exp(-2.0 * math.pi * N00 * self.ds)
        """one-step autoregression coefficient"""
        self.innovation_std = math.sqrt(
            self.variance * -math.expm1(-4.0 * math.pi * N00 * self.ds))
        """standard deviation of the one-step innovation [m]"""
        self._gps = self.speed / self.ds      # grid points per second
        self._lag = self.wheelbase / self.ds  # wheelbase in grid steps
        self.reset()

    def reset(self) -> None:
        """Restart the road from its seed (the same realisation again)."""
        self._rng = np.random.default_rng(self.seed)
        self._buf = np.zeros(max(2 * self.block + 2, 64))
        self._kept: int | None = None    # _buf is FIRST_BLOCKS's (its capacity here): not ours
        self._n = 1                      # h_j for j = _base .. _base + _n - 1 in _buf[:_n]
        self._base = 0
        self._end = 1                    # one past the last generated index

    @property
    def buffer_len(self) -> int:
        """Number of grid points held in memory (bounded; see class notes)."""
        return self._n

    @property
    def window(self) -> tuple[int, int]:
        """Grid indices ``(first, one past last)`` held in memory."""
        return self._base, self._end

    def _generate(self, upto: int, keep_from: int) -> None:
        """Extend the grid to index `upto`, dropping points below `keep_from`."""
        if self._end <= upto and self._kept is not None:   # a kept first block's grid,
            own = np.zeros(self._kept)                       # copied before it is written
            own[:self._n] = self._buf
            self._buf, self._kept = own, None
        while self._end <= upto:
            # keep the last point: the recursion continues from it
            drop = min(keep_from, self._end - 1) - self._base
            n = self._n
            if drop > 0:
                self._buf[:n - drop] = self._buf[drop:n]
                n -= drop
                self._base += drop
            if n + self.block > self._buf.size:
                grown = np.zeros(max(2 * self._buf.size, n + self.block))
                grown[:n] = self._buf[:n]
                self._buf = grown
            e = self._rng.standard_normal(self.block)
            ou_extend(self._buf, n, self.phi, self.innovation_std, e)
            self._n = n + self.block
            self._end += self.block

    def heights(self, j0: int, j1: int) -> np.ndarray:
        """Grid values h_j [m] for j0 <= j < j1 (generating as needed; j < 0 is flat)."""
        if j1 <= j0:
            return np.zeros(0)
        if j1 > self._end:
            self._generate(j1 - 1, self._base)  # never drops: sample() may still need it
        lo = max(j0, 0)
        if lo < self._base:
            raise ValueError(f'grid index {lo} was dropped (window starts at {self._base}); '
                             'sample with non-decreasing time or create a new road')
        out = np.zeros(j1 - j0)
        if j1 > lo:
            out[lo - j0:] = self._buf[lo - self._base:j1 - self._base]
        return out

    def values(self, t: float) -> tuple[float, float, float, float]:
        """Floats ``(z01, z02, dz01/dt, dz02/dt)`` [m, m, m/s, m/s] at `t` [s], as `sample`."""
        gf = t * self._gps
        jf, _ = grid_locate(gf)
        jr, _ = grid_locate(gf - self._lag)
        if jf + 1 >= self._end:
            self._generate(jf + 1, max(jr - self.block, 0))
        if 0 <= jr < self._base or 0 <= jf < self._base:
            self._dropped(t)
        return grid_values(float(t), self._gps, self._lag, self._base, self._buf)

    def sample_block(self, k0: int, n: int, dt: float, out: np.ndarray | None = None
                     ) -> np.ndarray:
        """Samples at t = k dt for k0 <= k < k0 + n, rows ``(z01, z02, dz01/dt, dz02/dt)``,
        into `out` if given (`Road.sample_block`).

        The same values as `values` at each t (one kernel call for the block).  For the
        first block of a fresh road, the grid comes from `first_blocks.FIRST_BLOCKS` when a
        road like it (the same fields, block and grid step) generated it for the same block
        before, with that road's state after it: the same samples, and the same road from
        there on.  The kept grid is read where it is kept (never written there), and copied
        only if the road goes on beyond it: a 10 s run of a study copies nothing.
        """
        out = block_out(out, n)
        if n == 0:
            return out
        key = None
        if self._end == 1:   # fresh: nothing generated since it was made or reset
            key = (self.speed, self.wheelbase, self.iso_class, self.seed, self.ds, self.block,
                   int(k0), int(n), float(dt))
            kept = FIRST_BLOCKS.get(key)
            if kept is not None:
                held, self._kept, base, end, rng = kept
                self._buf = held   # the table's own: `_generate` copies it before it writes
                self._n, self._base, self._end = held.size, base, end
                self._rng.bit_generator.state = rng
                key = None
        self._sample_block(k0, n, dt, out)
        if key is not None:   # the points held, the buffer's size, the indices, the draws
            FIRST_BLOCKS.put(key, (self._buf[:self._n].copy(), self._buf.size, self._base,
                                   self._end, self._rng.bit_generator.state))
        return out

    def _sample_block(self, k0: int, n: int, dt: float, out: np.ndarray) -> None:
        t0, t1 = k0 * dt, (k0 + n - 1) * dt
        jf1, _ = grid_locate(t1 * self._gps)
        jr0, _ = grid_locate(t0 * self._gps - self._lag)
        jf0, _ = grid_locate(t0 * self._gps)
        if jf1 + 1 >= self._end:
            self._generate(jf1 + 1, max(jr0 - self.block, 0))
        if 0 <= jr0 < self._base or 0 <= jf0 < self._base:
            self._dropped(t0)
        grid_block(int(k0), float(dt), self._gps, self._lag, self._base, self._buf, out)

    def _dropped(self, t: float):
        raise ValueError(f'RandomRoad.sample(t={t!r}): this part of the road was dropped '
                         f'(memory holds s >= {self._base * self.ds:g} m); sample with '
                         'non-decreasing time or create a new road')

    def __repr__(self) -> str:
        return (f'RandomRoad(speed={self.speed!r}, wheelbase={self.wheelbase!r}, '
                f'iso_class={self.iso_class!r}, seed={self.seed!r}, ds={self.ds!r})')

