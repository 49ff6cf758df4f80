"""The half-car across vehicles: the plant's arithmetic with the vehicle index innermost, so
that the compiler runs eight vehicles in one AVX-512 register (docs/kernels.md, "The plant
across vehicles").

Structure of arrays: a state is eight rows (G,) of their own (a tuple), the coefficients are
(12, G), the road rows of a block (n, 4, G), the outputs of a step sixteen rows (G,).  Per
vehicle these are `model.outputs_into` and `integrators.rk4_halfcar_into`, the same
operations in the same order, with `model.poly_sincos` for sin and cos: a vehicle whose
pitch stays within `model.POLY_BOUND` and whose values are finite gets the bits of the
scalar kernels.  Any other is flagged (a compare, no branch) and its step done again by
those kernels (`redo_outputs`, `redo_rk4`), which then use libm as `model.sincos` does.

The loops are inlined helpers (`kernel(inline=True)`) of a caller compiled with
`kernel(vector=True)` (every array argument not aliasing the others, numpy's error model):
what LLVM needs to vectorise them.  The RK4 body is written out in its loop: the same code
in a helper called per vehicle was not vectorised.
"""

from __future__ import annotations

import math

from halfcar_plant.integrators import rk4_halfcar_into
from halfcar_plant.jit import kernel
from halfcar_plant.model import (NOUTPUTS, NSTATES, POLY_BOUND, motion, output_values,
                                 outputs_into, poly_sincos)


@kernel(inline=True)
def lane_accelerations(zc, th, zf, zr, zcd, thd, zfd, zrd, u1, u2, z01, z02, C, q):
    """`model.accelerations` of vehicle q (coefficients ``C[:, q]``), `poly_sincos` for sin
    and cos."""
    s, co = poly_sincos(th)
    return motion(zc, th, zf, zr, zcd, thd, zfd, zrd, u1, u2, z01, z02, s, co,
                  C[0, q], C[1, q], C[2, q], C[3, q], C[4, q], C[5, q], C[6, q], C[7, q],
                  C[8, q], C[9, q], C[10, q], C[11, q])


@kernel(inline=True)
def outputs_lanes(X, C, ua, R, i, Y, flag):
    """`model.outputs_into` of every vehicle at step i into the rows `Y` (16 of (G,)), the
    force `ua` (2, G) of the last step and the road ``R[i]`` (4, G); ``flag[q]`` 1 when
    vehicle q's pitch is beyond the bound or a state or output is not finite, else 0.
    Returns the flags or'ed."""
    anyflag = 0
    for q in range(flag.shape[0]):
        zc, th, zf, zr = X[0][q], X[1][q], X[2][q], X[3][q]
        zcd, thd, zfd, zrd = X[4][q], X[5][q], X[6][q], X[7][q]
        z01, z02 = R[i, 0, q], R[i, 1, q]
        s, co, d_f, d_r, dd_f, dd_r, zc_dd, th_dd, _, _ = lane_accelerations(
            zc, th, zf, zr, zcd, thd, zfd, zrd, ua[0, q], ua[1, q], z01, z02, C, q)
        o, ang_acc = output_values(zc, zf, zr, zcd, thd, z01, z02, C[2, q], C[3, q], C[8, q],
                                   C[9, q], s, co, d_f, d_r, dd_f, dd_r, zc_dd, th_dd)
        (Y[0][q], Y[1][q], Y[2][q], Y[3][q], Y[4][q], Y[5][q], Y[6][q], Y[7][q], Y[8][q], Y[9][q],
         Y[10][q], Y[11][q], Y[12][q], Y[13][q], Y[14][q], Y[15][q]) = o
        # every state and output finite <=> their sum times zero is zero (no branch; a sum
        # of finite values that overflows flags too: the scalar kernels then decide)
        total = (zc + th + zf + zr + zcd + thd + zfd + zrd + zc_dd + th_dd + d_f + d_r + dd_f
                 + dd_r + ang_acc + o[12] + o[13])
        f = 1 if (abs(th) > POLY_BOUND) | (total * 0.0 != 0.0) else 0
        flag[q] = f
        anyflag |= f
    return anyflag


@kernel(inline=True)
def rk4_lanes(X, XN, C, ua, R, i, dt, flag):
    """`integrators.rk4_halfcar_into` of every vehicle, X -> XN (8 rows each), with the force
    `ua` (2, G) and the road ``R[i]`` held; ``flag[q]`` 1 when a stage's pitch is beyond the
    bound, else 0.  Returns the flags or'ed."""
    h2 = 0.5 * dt
    h6 = dt / 6.0
    anyflag = 0
    for q in range(flag.shape[0]):
        u1, u2, z01, z02 = ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q]
        x0, x1, x2, x3 = X[0][q], X[1][q], X[2][q], X[3][q]
        x4, x5, x6, x7 = X[4][q], X[5][q], X[6][q], X[7][q]
        r = lane_accelerations(x0, x1, x2, x3, x4, x5, x6, x7, u1, u2, z01, z02, C, q)
        far = abs(x1)
        a0, a1, a2, a3 = r[6], r[7], r[8], r[9]
        y0, y1, y2, y3 = x0 + h2 * x4, x1 + h2 * x5, x2 + h2 * x6, x3 + h2 * x7
        y4, y5, y6, y7 = x4 + h2 * a0, x5 + h2 * a1, x6 + h2 * a2, x7 + h2 * a3
        r = lane_accelerations(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        b0, b1, b2, b3 = r[6], r[7], r[8], r[9]
        v0, v1, v2, v3 = y4, y5, y6, y7
        y0, y1, y2, y3 = x0 + h2 * v0, x1 + h2 * v1, x2 + h2 * v2, x3 + h2 * v3
        y4, y5, y6, y7 = x4 + h2 * b0, x5 + h2 * b1, x6 + h2 * b2, x7 + h2 * b3
        r = lane_accelerations(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        c0, c1, c2, c3 = r[6], r[7], r[8], r[9]
        w0, w1, w2, w3 = y4, y5, y6, y7
        y0, y1, y2, y3 = x0 + dt * w0, x1 + dt * w1, x2 + dt * w2, x3 + dt * w3
        y4, y5, y6, y7 = x4 + dt * c0, x5 + dt * c1, x6 + dt * c2, x7 + dt * c3
        r = lane_accelerations(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        XN[0][q] = x0 + h6 * (x4 + 2.0 * (v0 + w0) + y4)
        XN[1][q] = x1 + h6 * (x5 + 2.0 * (v1 + w1) + y5)
        XN[2][q] = x2 + h6 * (x6 + 2.0 * (v2 + w2) + y6)
        XN[3][q] = x3 + h6 * (x7 + 2.0 * (v3 + w3) + y7)
        XN[4][q] = x4 + h6 * (a0 + 2.0 * (b0 + c0) + r[6])
        XN[5][q] = x5 + h6 * (a1 + 2.0 * (b1 + c1) + r[7])
        XN[6][q] = x6 + h6 * (a2 + 2.0 * (b2 + c2) + r[8])
        XN[7][q] = x7 + h6 * (a3 + 2.0 * (b3 + c3) + r[9])
        f = 1 if far > POLY_BOUND else 0
        flag[q] = f
        anyflag |= f
    return anyflag


@kernel(inline=True)
def rows8(a):
    """The eight rows of `a` (8, G) as a tuple of views: a state for the loops."""
    return a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]


@kernel(inline=True)
def rows16(a):
    """The sixteen rows of `a` (16, G) as a tuple of views: the outputs for the loops."""
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12],
            a[13], a[14], a[15])


@kernel(inline=True)
def copy_lanes(src, dst, G):
    """The state rows `src` into `dst` (8 rows (G,) each)."""
    for q in range(G):
        for j in range(NSTATES):
            dst[j][q] = src[j][q]


@kernel
def redo_outputs(X, c, ua, R, i, q, x, w, out, Y):
    """Vehicle q's outputs of step i by the scalar kernels (`model.sincos`: libm beyond the
    bound) into the rows `Y`; `c` its coefficients (12,), `x`, `w`, `out` work arrays.
    Returns -1, or as `graph.run_block` the first non-finite state j or output 8 + j."""
    for j in range(NSTATES):
        x[j] = X[j][q]
        if not math.isfinite(x[j]):
            return j
    w[0], w[1], w[2], w[3] = ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q]
    outputs_into(x, w, c, out)
    for j in range(NOUTPUTS):
        if not math.isfinite(out[j]):
            return NSTATES + j
    for j in range(NOUTPUTS):
        Y[j][q] = out[j]
    return -1


@kernel
def redo_rk4(X, XN, c, ua, R, i, dt, q, x, w, xn, stages):
    """Vehicle q's RK4 step by the scalar kernels, X -> XN; `x`, `w`, `xn`, `stages` work
    arrays."""
    for j in range(NSTATES):
        x[j] = X[j][q]
    w[0], w[1], w[2], w[3] = ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q]
    rk4_halfcar_into(x, w, c, dt, xn, stages)
    for j in range(NSTATES):
        XN[j][q] = xn[j]
