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
what LLVM needs to vectorise them.  The RK4 stages are inlined helpers on tuples of floats
(`rk4_stage`, `rk4_combine`): the same code in a (non-inlined) helper called per vehicle was
not vectorised.
"""

from __future__ import annotations

import math

from halfcar_plant.integrators import rk4_halfcar_into
from halfcar_plant.jit import kernel
from halfcar_plant.model import (NOUTPUTS, NSTATES, POLY_BOUND, motion, output_values,
                                 outputs_into, poly_sincos)


@kernel(inline=True)
def lane_accelerations(x, u1, u2, z01, z02, C, q):
    """`model.accelerations` of vehicle q (state `x` a tuple of 8 floats, coefficients
    ``C[:, q]``), `poly_sincos` for sin and cos."""
    s, co = poly_sincos(x[1])
    return motion(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], u1, u2, z01, z02, s, co,
                  C[0, q], C[1, q], C[2, q], C[3, q], C[4, q], C[5, q], C[6, q], C[7, q],
                  C[8, q], C[9, q], C[10, q], C[11, q])


@kernel(inline=True)
def rk4_stage(x, k, h):
    """``x + h k`` on tuples of 8 floats: the state of an RK4 stage, as `rk4_halfcar_into`'s
    loop computes it."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7])


@kernel(inline=True)
def rk4_combine(x, k1, k2, k3, k4, h6):
    """``x + h6 (k1 + 2 (k2 + k3) + k4)`` on tuples of 8 floats: RK4's step, in
    `rk4_halfcar_into`'s order."""
    return (x[0] + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            x[1] + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            x[2] + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            x[3] + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
            x[4] + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
            x[5] + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
            x[6] + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
            x[7] + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]))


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
            (zc, th, zf, zr, zcd, thd, zfd, zrd), ua[0, q], ua[1, q], z01, z02, C, q)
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
        x = (X[0][q], X[1][q], X[2][q], X[3][q], X[4][q], X[5][q], X[6][q], X[7][q])
        k1 = x[4:8] + lane_accelerations(x, u1, u2, z01, z02, C, q)[6:10]
        y = rk4_stage(x, k1, h2)
        k2 = y[4:8] + lane_accelerations(y, u1, u2, z01, z02, C, q)[6:10]
        far = max(abs(x[1]), abs(y[1]))
        y = rk4_stage(x, k2, h2)
        k3 = y[4:8] + lane_accelerations(y, u1, u2, z01, z02, C, q)[6:10]
        far = max(far, abs(y[1]))
        y = rk4_stage(x, k3, dt)
        k4 = y[4:8] + lane_accelerations(y, u1, u2, z01, z02, C, q)[6:10]
        far = max(far, abs(y[1]))
        (XN[0][q], XN[1][q], XN[2][q], XN[3][q], XN[4][q], XN[5][q], XN[6][q],
         XN[7][q]) = rk4_combine(x, k1, k2, k3, k4, h6)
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


@kernel(nrt=False)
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


@kernel(nrt=False)
def redo_rk4(X, XN, c, ua, R, i, dt, q, x, w, xn, stages):
    """Vehicle q's RK4 step by the scalar kernels, X -> XN; `x`, `w`, `xn`, `stages` work
    arrays."""
    for j in range(NSTATES):
        x[j] = X[j][q]
    w[0], w[1], w[2], w[3] = ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q]
    rk4_halfcar_into(x, w, c, dt, xn, stages)
    for j in range(NSTATES):
        XN[j][q] = xn[j]
