"""A profile on the uniform grid s_j = j ds under both wheels: the compiled interpolant.

`grid_values` reads the linear interpolant of grid heights h_j at the front
wheel (s = V t) and the rear one (s = V t - L), with the slope of the segment
ahead as the rate; `grid_block` does so for a block of steps.  `RandomRoad`
(iso8608.py) holds the grid; these kernels know nothing of how it was made.
"""

from __future__ import annotations

import math

from halfcar_plant.jit import kernel

__all__ = ['grid_locate', 'grid_values', 'grid_block']

_SNAP = 1.0e-6
"""A grid coordinate within this many grid steps of an integer is taken as on-grid."""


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


@kernel(nogil=True)
def grid_block(k0, dt, gps, lag, base, buf, out):
    """`grid_values` at t = (k0 + i) dt into the rows of `out` (n, 4)."""
    for i in range(out.shape[0]):
        zf, zr, rf, rr = grid_values((k0 + i) * dt, gps, lag, base, buf)
        out[i, 0] = zf
        out[i, 1] = zr
        out[i, 2] = rf
        out[i, 3] = rr
