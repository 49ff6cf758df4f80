"""Road profiles under the half-car's wheels (ROS-free core).

Every road is a *spatial* profile h(s) [m] driven at a constant speed V
[m/s]: the front wheel is at s = V t, the rear wheel one wheelbase L behind
it, at s = V t - L, and h(s) = 0 for s < 0 (the car starts on flat road, so
the rear wheel meets the profile L/V later; SPEC section 8).  The rate under
a wheel is dz/dt = V h'(s).

Every road object has ``sample(t) -> (z, z_rate)``: two new float arrays of
shape (2,), ``[front, rear]`` road height z01, z02 [m] and their rates
[m/s], at time `t` [s].

===================  =============================================  ===========
road                 profile h(s)                                    paper
===================  =============================================  ===========
`BumpRoad`           (H/2)(1 - cos(2 pi s / l)) for 0 <= s <= l       eq. (34)
`SineRoad`           A sin(2 pi f s / V) for s >= 0                   eq. (35)
`RandomRoad`         ISO 8608 class A-H, filtered white noise         eq. (36)
`TabulatedRoad`      replay of recorded samples (a bag's road/profile)
===================  =============================================  ===========

`make_road` builds one from ``road_node`` parameter values
(`ROAD_PARAMETERS`, SPEC section 4); `stack_roads` puts N roads side by
side for batched simulations.  The mathematics and the choices the paper
leaves open are in docs/roads.md.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from halfcar_plant.jit import kernel
from halfcar_plant.parameters import (INTEGER, PLANT_NODE_PARAMETERS, PLANT_PARAMETERS, STRING,
                                      ParameterError, ParamSpec, resolve)

__all__ = [
    'ISO_CLASSES', 'N0', 'N00', 'ROAD_PARAMETERS', 'BumpRoad', 'SineRoad', 'RandomRoad',
    'TabulatedRoad', 'StackedRoad', 'make_road', 'stack_roads', 'sample_series',
    'iso8608_gd', 'iso8608_band', 'iso8608_psd', 'random_road_variance', 'ParameterError',
]

ISO_CLASSES: tuple[str, ...] = ('A', 'B', 'C', 'D', 'E', 'F', 'G', 'H')
"""ISO 8608 road classes, smoothest first."""

N0 = 0.1
"""ISO 8608 reference spatial frequency n0 [cycle/m]."""

N00 = 0.011
"""Low-frequency corner n00 of the filtered-white-noise road [cycle/m] (the paper's f0)."""

_GD_A = 16.0e-6
"""Geometric-mean Gd(n0) of class A [m^3] (n-convention); each class is 4x the previous."""

_SNAP = 1.0e-6
"""A grid coordinate within this many grid steps of an integer is taken as on-grid."""

ROAD_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('profile', 'sine', 'road profile [no unit]: bump (eq. 34), sine (eq. 35) or '
              'random (ISO 8608, eq. 36)', STRING, choices=('bump', 'sine', 'random')),
    ParamSpec('speed', 15.0, 'vehicle speed V [m/s]; the front wheel is at s = V t',
              low=0.5, high=60.0),
    ParamSpec('wheelbase', 3.0, 'axle distance a + b [m]; the rear wheel is at s = V t - '
              'wheelbase', low=0.4, high=10.0),
    ParamSpec('bump_height', 0.05, 'bump height H of eq. (34) [m]; negative gives a pothole',
              low=-0.5, high=0.5),
    ParamSpec('bump_length', 3.0, 'bump length l of eq. (34) along the road [m]',
              low=0.1, high=100.0),
    ParamSpec('sine_amplitude', 0.006, 'sine road amplitude A of eq. (35) [m]',
              low=0.0, high=0.2),
    ParamSpec('sine_frequency', 1.0, 'sine road frequency f under a wheel [Hz]; spatial '
              'wavelength V/f [m]', low=0.0, high=100.0),
    ParamSpec('iso_class', 'D', 'ISO 8608 class of the random road [no unit], A (smoothest) '
              'to H; Gd(0.1 cycle/m) = 16e-6 * 4^k [m^3] for the k-th class', STRING,
              choices=ISO_CLASSES),
    ParamSpec('seed', 1, 'seed of the random road [integer, no unit]; the same seed gives '
              'the same road', INTEGER, low=0, high=2**31 - 1),
)
"""Parameters of ``road_node`` (SPEC section 4); all read-only."""

ROAD_NODE_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    s for s in PLANT_PARAMETERS + PLANT_NODE_PARAMETERS
    if s.name in ('mode', 'rate_hz', 'duration'))
"""Node-only parameters of road_node: the plant's own ``mode``, ``rate_hz`` and ``duration``
specs (the road follows the plant's clock and publishes no sample past the plant's last
step; the embedded graph takes all three from the plant)."""


# --------------------------------------------------------------------------- ISO 8608

def _class_index(iso_class: str) -> int:
    try:
        return ISO_CLASSES.index(iso_class)
    except ValueError:
        raise ValueError(f'iso_class = {iso_class!r}: expected one of '
                         f'{", ".join(ISO_CLASSES)}') from None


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


# --------------------------------------------------------------------------- roads

def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} = {value!r}: expected a finite number > 0')
    return value


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value!r}: expected a finite number')
    return value


def _non_negative(name: str, value: float) -> float:
    value = _finite(name, value)
    if value < 0.0:
        raise ValueError(f'{name} = {value!r}: expected >= 0')
    return value


class _Road:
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

    def sample_block(self, k0: int, n: int, dt: float) -> np.ndarray:
        """Samples at t = k dt for k0 <= k < k0 + n, as rows ``(z01, z02, dz01/dt, dz02/dt)``.

        Returns an array (n, 4); the values are those of `values` at each t.
        """
        out = np.empty((n, 4))
        for i in range(n):
            out[i] = self.values((k0 + i) * dt)
        return out


@kernel
def bump_height(s, height, length, k):
    """Bump profile h(s) [m] and slope h'(s) of eq. (34); `k` = 2 pi / length [1/m]."""
    if s < 0.0 or s > length:
        return 0.0, 0.0
    ks = k * s
    half = 0.5 * height
    return half * (1.0 - math.cos(ks)), half * k * math.sin(ks)


@kernel
def sine_height(s, amplitude, k):
    """Sine profile h(s) [m] and slope h'(s) of eq. (35); `k` = 2 pi f / V [1/m]."""
    if s < 0.0:
        return 0.0, 0.0
    ks = k * s
    return amplitude * math.sin(ks), amplitude * k * math.cos(ks)


@kernel
def spatial_values(t, speed, wheelbase, kind, p0, p1, p2):
    """``(z01, z02, dz01/dt, dz02/dt)`` of a closed-form road at `t` [s].

    `kind` 0: bump (p0 height, p1 length, p2 2 pi/length); 1: sine (p0
    amplitude, p2 its wavenumber; p1 unused).
    """
    sf = speed * t
    sr = sf - wheelbase
    if kind == 0:
        zf, slope_f = bump_height(sf, p0, p1, p2)
        zr, slope_r = bump_height(sr, p0, p1, p2)
    else:
        zf, slope_f = sine_height(sf, p0, p2)
        zr, slope_r = sine_height(sr, p0, p2)
    return zf, zr, speed * slope_f, speed * slope_r


@kernel
def spatial_block(k0, dt, speed, wheelbase, kind, p0, p1, p2, out):
    """`spatial_values` at t = (k0 + i) dt into the rows of `out` (n, 4)."""
    for i in range(out.shape[0]):
        zf, zr, rf, rr = spatial_values((k0 + i) * dt, speed, wheelbase, kind, p0, p1, p2)
        out[i, 0] = zf
        out[i, 1] = zr
        out[i, 2] = rf
        out[i, 3] = rr


class _SpatialRoad(_Road):
    """A closed-form profile h(s) under both wheels: the front at s = V t, the rear L behind."""

    def values(self, t: float) -> tuple[float, float, float, float]:
        """Floats ``(z01, z02, dz01/dt, dz02/dt)`` [m, m, m/s, m/s] at `t` [s] (any t)."""
        return spatial_values(float(t), self.speed, self.wheelbase, *self._kernel_args())

    def sample_block(self, k0: int, n: int, dt: float) -> np.ndarray:
        """Samples at t = k dt for k0 <= k < k0 + n, rows ``(z01, z02, dz01/dt, dz02/dt)``."""
        out = np.empty((n, 4))
        spatial_block(int(k0), float(dt), self.speed, self.wheelbase, *self._kernel_args(), out)
        return out


@dataclass(frozen=True)
class BumpRoad(_SpatialRoad):
    """One cosine bump, eq. (34), as a spatial profile.

    h(s) = (H/2)(1 - cos(2 pi s / l)) for 0 <= s <= l, else 0.  The front
    wheel is on the bump for 0 <= t <= l/V; the rear wheel L/V later.

    Parameters
    ----------
    speed : float
        Vehicle speed V [m/s], > 0.
    wheelbase : float
        Axle distance L = a + b [m], >= 0.
    height : float
        Bump height H [m] (negative: a pothole).
    length : float
        Bump length l along the road [m], > 0.
    """

    speed: float = 15.0
    wheelbase: float = 3.0
    height: float = 0.05
    length: float = 3.0
    profile: str = field(default='bump', init=False)
    _k: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self):
        speed = _positive('speed', self.speed)
        length = _positive('length', self.length)
        wheelbase = _non_negative('wheelbase', self.wheelbase)
        height = _finite('height', self.height)
        for name, value in (('speed', speed), ('wheelbase', wheelbase), ('height', height),
                            ('length', length), ('_k', 2.0 * math.pi / length)):
            object.__setattr__(self, name, value)

    def height_at(self, s: float) -> tuple[float, float]:
        """Profile h(s) [m] and slope h'(s) [m/m] at road position `s` [m]."""
        return bump_height(float(s), self.height, self.length, self._k)

    def _kernel_args(self):
        return 0, self.height, self.length, self._k


@dataclass(frozen=True)
class SineRoad(_SpatialRoad):
    """Sinusoidal road, eq. (35), as a spatial profile.

    h(s) = A sin(2 pi f s / V) for s >= 0, else 0, so that
    z01(t) = A sin(2 pi f t) for t >= 0 and z02(t) = z01(t - L/V).

    Parameters
    ----------
    speed : float
        Vehicle speed V [m/s], > 0.
    wheelbase : float
        Axle distance L = a + b [m], >= 0.
    amplitude : float
        Amplitude A [m].
    frequency : float
        Frequency f under a wheel [Hz], >= 0; the wavelength is V/f [m].
    """

    speed: float = 15.0
    wheelbase: float = 3.0
    amplitude: float = 0.006
    frequency: float = 1.0
    profile: str = field(default='sine', init=False)
    _k: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self):
        speed = _positive('speed', self.speed)
        wheelbase = _non_negative('wheelbase', self.wheelbase)
        amplitude = _finite('amplitude', self.amplitude)
        frequency = _non_negative('frequency', self.frequency)
        for name, value in (('speed', speed), ('wheelbase', wheelbase),
                            ('amplitude', amplitude), ('frequency', frequency),
                            ('_k', 2.0 * math.pi * frequency / speed)):
            object.__setattr__(self, name, value)

    def height_at(self, s: float) -> tuple[float, float]:
        """Profile h(s) [m] and slope h'(s) [m/m] at road position `s` [m]."""
        return sine_height(float(s), self.amplitude, self._k)

    def _kernel_args(self):
        return 1, self.amplitude, 0.0, self._k


@kernel
def ou_extend(buf, n, phi, c, e):
    """Continue the recursion h_{j+1} = phi h_j + c e_j from ``buf[n - 1]`` into buf[n:]."""
    x = buf[n - 1]
    for i in range(e.shape[0]):
        x = phi * x + c * e[i]
        buf[n + i] = x


@kernel
def grid_locate(g):
    """Grid index j and fraction in [0, 1) of grid coordinate `g`, snapped to the grid."""
    j = math.floor(g)
    frac = g - j
    if frac < _SNAP:
        frac = 0.0
    elif frac > 1.0 - _SNAP:
        j += 1
        frac = 0.0
    return j, frac


@kernel
def grid_values(t, gps, lag, base, buf):
    """``(z01, z02, dz01/dt, dz02/dt)`` at `t` [s] of the linear interpolant of grid `buf`.

    `gps` grid points per second, `lag` the wheelbase in grid steps, `base`
    the grid index of ``buf[0]``; negative indices are flat road.
    """
    gf = t * gps
    jf, ff = grid_locate(gf)
    jr, fr = grid_locate(gf - lag)
    zf = rf = zr = rr = 0.0
    if jf >= 0:
        h0 = buf[jf - base]
        dh = buf[jf + 1 - base] - h0
        zf = h0 + ff * dh
        rf = gps * dh
    if jr >= 0:
        h0 = buf[jr - base]
        dh = buf[jr + 1 - base] - h0
        zr = h0 + fr * dh
        rr = gps * dh
    return zf, zr, rf, rr


@kernel
def grid_block(k0, dt, gps, lag, base, buf, out):
    """`grid_values` at t = (k0 + i) dt into the rows of `out` (n, 4)."""
    for i in range(out.shape[0]):
        zf, zr, rf, rr = grid_values((k0 + i) * dt, gps, lag, base, buf)
        out[i, 0] = zf
        out[i, 1] = zr
        out[i, 2] = rf
        out[i, 3] = rr


class RandomRoad(_Road):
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
        self.speed = _positive('speed', speed)
        self.wheelbase = _non_negative('wheelbase', wheelbase)
        self.iso_class = str(iso_class)
        self.gd_n0 = iso8608_gd(self.iso_class)
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f'seed = {seed!r}: expected an integer >= 0')
        self.seed = int(seed)
        self.ds = self.speed * _positive('dt', dt) if ds is None else _positive('ds', ds)
        if isinstance(block, bool) or int(block) != block or block < 1:
            raise ValueError(f'block = {block!r}: expected an integer >= 1')
        self.block = int(block)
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

    def sample_block(self, k0: int, n: int, dt: float) -> np.ndarray:
        """Samples at t = k dt for k0 <= k < k0 + n, rows ``(z01, z02, dz01/dt, dz02/dt)``.

        The same values as `values` at each t (one kernel call for the block).
        """
        out = np.empty((n, 4))
        if n == 0:
            return out
        t0, t1 = k0 * dt, (k0 + n - 1) * dt
        jf1, _ = grid_locate(t1 * self._gps)
        jr0, _ = grid_locate(t0 * self._gps - self._lag)
        jf0, _ = grid_locate(t0 * self._gps)
        if jf1 + 1 >= self._end:
            self._generate(jf1 + 1, max(jr0 - self.block, 0))
        if 0 <= jr0 < self._base or 0 <= jf0 < self._base:
            self._dropped(t0)
        grid_block(int(k0), float(dt), self._gps, self._lag, self._base, self._buf, out)
        return out

    def _dropped(self, t: float):
        raise ValueError(f'RandomRoad.sample(t={t!r}): this part of the road was dropped '
                         f'(memory holds s >= {self._base * self.ds:g} m); sample with '
                         'non-decreasing time or create a new road')

    def __repr__(self) -> str:
        return (f'RandomRoad(speed={self.speed!r}, wheelbase={self.wheelbase!r}, '
                f'iso_class={self.iso_class!r}, seed={self.seed!r}, ds={self.ds!r})')


class TabulatedRoad(_Road):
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


class StackedRoad:
    """N roads side by side, for batched simulations.

    Parameters
    ----------
    roads : sequence of road objects
        Each with ``sample(t) -> (z, z_rate)`` of shape (2,); roads that
        also have ``values(t)`` (all of this module's) are sampled without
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


def make_road(values: Mapping[str, Any] | None = None, dt: float = 1.0e-3):
    """Build the road a ``road_node`` with these parameters would publish.

    Parameters
    ----------
    values : mapping, optional
        ``road_node`` parameter overrides (`ROAD_PARAMETERS`); the rest
        take their defaults.
    dt : float
        Sample period [s] of the caller (the plant's dt); the random road's
        grid step is ``speed * dt``.

    Returns
    -------
    BumpRoad, SineRoad or RandomRoad

    Raises
    ------
    ParameterError
        For an unknown parameter or an out-of-range value; the message names
        the parameter, the value and the allowed range.
    """
    return road_from_values(resolve(ROAD_PARAMETERS, values, node='road_node'), dt)


def road_from_values(p: Mapping[str, Any], dt: float = 1.0e-3):
    """`make_road` of values already resolved against `ROAD_PARAMETERS` (not validated again)."""
    if p['profile'] == 'bump':
        return BumpRoad(p['speed'], p['wheelbase'], p['bump_height'], p['bump_length'])
    if p['profile'] == 'sine':
        return SineRoad(p['speed'], p['wheelbase'], p['sine_amplitude'], p['sine_frequency'])
    return RandomRoad(p['speed'], p['wheelbase'], p['iso_class'], p['seed'], dt=dt)
