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


@kernel(inline=True)
def grid_locate(g):
    """Grid index j and fraction in [0, 1) of grid coordinate `g`, snapped to the grid.

    Without branches (selects): `grid_block`'s loop has no branch to mispredict."""
    j = math.floor(g)
    frac = g - j
    up = frac > 1.0 - _SNAP
    j = j + 1 if up else j
    frac = 0.0 if (frac < _SNAP) | up else frac
    return j, frac


@kernel(inline=True)
def _wheel(g, gps, base, buf):
    """``(z, dz/dt)`` at grid coordinate `g` of one wheel: the linear interpolant of `buf`
    (at least two heights, ``buf[0]`` at index `base`), flat road (0, 0) before index 0.
    Both heights are read either way and the result selected: no branch."""
    j, frac = grid_locate(g)
    ok = j >= 0
    i0 = j - base if ok else 0
    h0 = buf[i0]
    dh = buf[i0 + 1] - h0
    return (h0 + frac * dh if ok else 0.0), (gps * dh if ok else 0.0)


@kernel(inline=True)
def grid_values(t, gps, lag, base, buf):
    """``(z01, z02, dz01/dt, dz02/dt)`` at `t` [s] of the linear interpolant of grid `buf`.
    `gps` grid points per second, `lag` the wheelbase in grid steps, `base`
    the grid index of ``buf[0]``; negative indices are flat road.
    """
    gf = t * gps
    zf, rf = _wheel(gf, gps, base, buf)
    zr, rr = _wheel(gf - lag, gps, base, buf)
    return zf, zr, rf, rr


@kernel(nogil=True, vector=True)
def grid_block(k0, dt, gps, lag, base, buf, out):
    """`grid_values` at t = (k0 + i) dt into the rows of `out` (n, 4): one loop without
    branches (selects), 5.5-8 ns a step (LLVM keeps it scalar: the heights' loads are
    data-dependent)."""
    for i in range(out.shape[0]):
        zf, zr, rf, rr = grid_values((k0 + i) * dt, gps, lag, base, buf)
        out[i, 0] = zf
        out[i, 1] = zr
        out[i, 2] = rf
        out[i, 3] = rr
