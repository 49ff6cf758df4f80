"""Deterministic spatial roads: one cosine bump (eq. 34) and a sinusoid (eq. 35).

Each is a closed-form profile h(s) [m] with its slope h'(s), evaluated by a
compiled kernel under the front wheel (s = V t) and the rear one (s = V t - L);
the rate under a wheel is V h'(s).  h(s) = 0 for s < 0: the car starts on flat
road (SPEC section 8, docs/roads.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from halfcar_plant.jit import kernel
from road_profile.base import Road, block_out, check_fields, finite, non_negative, positive

__all__ = ['BumpRoad', 'SineRoad', 'bump_height', 'sine_height', 'spatial_values',
           'spatial_block']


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


class _SpatialRoad(Road):
    """A closed-form profile h(s) under both wheels: the front at s = V t, the rear L behind."""

    def values(self, t: float) -> tuple[float, float, float, float]:
        """Floats ``(z01, z02, dz01/dt, dz02/dt)`` [m, m, m/s, m/s] at `t` [s] (any t)."""
        return spatial_values(float(t), self.speed, self.wheelbase, *self._kernel_args())

    def sample_block(self, k0: int, n: int, dt: float, out: np.ndarray | None = None
                     ) -> np.ndarray:
        """Samples at t = k dt for k0 <= k < k0 + n, rows ``(z01, z02, dz01/dt, dz02/dt)``,
        into `out` if given (`Road.sample_block`)."""
        out = block_out(out, n)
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
        check_fields(self, speed=positive, length=positive, wheelbase=non_negative,
                     height=finite)
        object.__setattr__(self, '_k', 2.0 * math.pi / self.length)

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
        check_fields(self, speed=positive, wheelbase=non_negative, amplitude=finite,
                     frequency=non_negative)
        object.__setattr__(self, '_k', 2.0 * math.pi * self.frequency / self.speed)

    def height_at(self, s: float) -> tuple[float, float]:
        """Profile h(s) [m] and slope h'(s) [m/m] at road position `s` [m]."""
        return sine_height(float(s), self.amplitude, self._k)

    def _kernel_args(self):
        return 1, self.amplitude, 0.0, self._k

