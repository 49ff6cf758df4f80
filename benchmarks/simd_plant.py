"""The passive half-car plant across vehicles (the vehicle index innermost, SIMD) with a
polynomial sin and cos of its own: the kernels of benchmarks/bench_simd_plant.py.

Structure of arrays: the state as eight rows (G,) of their own, coefficients (12, G), road
rows (n, 4, G), the record as 31 columns (n, G) of their own.  Per step the outputs
(`model.outputs_into`'s arithmetic), the record row, then RK4's four stages
(`integrators.rk4_halfcar_into`'s), the same operations in the same order per vehicle; only
sin and cos differ (`sincos`; docs/kernels.md, "The plant across vehicles, measured").
``fused``: one loop over the vehicles per step, the whole step in its body; ``split``: two,
the outputs and record row, then RK4 (where a real loop would call the controllers between
them); ``staged``: one loop per evaluation, the stages stored between them.

A vehicle whose pitch leaves |theta| <= `POLY_BOUND` in any of a step's five evaluations, or
whose state or outputs are not finite, is flagged in the vector loop (a compare and a store,
no branch) and its step done again after it by today's scalar kernels (libm) from the same
state: each vehicle's bits depend on its own rows only, and a non-finite vehicle stops as
`graph.vehicle_block` stops it.

What makes LLVM vectorise it (numba 0.68, fastmath off, no FMA): ``error_model='numpy'`` (the
default 'python' checks every division for zero, a branch), every helper inlined
(``inline='always'``: an array passed to a call is reference-counted, a call in the loop),
and every array the loop writes a separate argument declared ``noalias`` (numba's own flag,
`allow_noalias`): rows of one 2-D array would need a run-time overlap check for each pair
(31 record columns: ~500 pairs, beyond LLVM's thresholds, and ~2,000 comparisons a call);
one compiled call per block (`fused_block`: the 47 arrays of a step's call cost reference
counts); and the RK4 body written out in the loop (in a helper inlined by numba, LLVM did not
vectorise it; the cause was not found).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from halfcar_plant.integrators import rk4_halfcar_into
from halfcar_plant.model import NOUTPUTS, NSTATES, outputs_into
from halfcar_plant.rundata import REC_FORCE, REC_OUTPUTS, REC_ROAD, REC_STATE, REC_T, RECORD_WIDTH

POLY_BOUND = 0.35
"""|theta| [rad] up to which `sincos` is the polynomial (20 degrees; a run's pitch is a few)."""
SIN_COEFFS = (-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0, -1.0 / 39916800.0,
              1.0 / 6227020800.0)
"""Taylor coefficients of sin(t)/t - 1 in powers z, z^2, ... of z = t^2 (t^3/3! ... t^13/13!):
the first term left out, t^15/15!, is < 1.1e-19 on the bound (3e-19 of sin: 0.003 ulp)."""
COS_COEFFS = (1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0, 1.0 / 479001600.0)
"""Taylor coefficients of (cos(t) - 1 + z/2)/z^2 (t^4/4! ... t^12/12!): the first term left
out, t^14/14!, is < 4.7e-18 on the bound (0.04 ulp of cos)."""
_S1, _S2, _S3, _S4, _S5, _S6 = SIN_COEFFS
_C2, _C3, _C4, _C5, _C6 = COS_COEFFS

if (REC_T, REC_ROAD, REC_OUTPUTS, REC_STATE, REC_FORCE, RECORD_WIDTH) != (0, 1, 5, 21, 29, 31):
    raise ImportError('simd_plant: the record layout of halfcar_plant.rundata changed; '
                      'outputs_row writes columns 0..30 by number')


def allow_noalias() -> None:
    """Let ``numba.njit(noalias=True)`` through: numba's own flag (parfors' gufuncs set it),
    which marks every array argument's data ``noalias`` for LLVM; not a public option."""
    from numba.core import cpu, options
    if not hasattr(cpu.CPUTargetOptions, 'noalias'):
        cpu.CPUTargetOptions.noalias = options.TargetOptions.Mapping('noalias')


_OPTS = dict(error_model='numpy', boundscheck=False)
_jit = numba.njit(cache=True, **_OPTS)
_inline = numba.njit(inline='always', **_OPTS)
if numba.config.DISABLE_JIT:
    _vec = _jit
else:
    allow_noalias()
    _vec = numba.njit(cache=True, noalias=True, **_OPTS)



@_inline
def sincos(t):
    """(sin t, cos t) for |t| <= POLY_BOUND: Horner in z = t^2; the leading terms added
    last (t + t z P(z); 1 - (z/2 - z^2 Q(z))) so the rounding is that of the last add."""
    z = t * t
    ps = _S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6))))
    pc = _C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))
    return t + t * (z * ps), 1.0 - (0.5 * z - z * (z * pc))


@_inline
def acc(zc, th, zf, zr, zcd, thd, zfd, zrd, u1, u2, z01, z02, C, q):
    """`model.accelerations` of vehicle q, its arithmetic and order, `sincos` for libm."""
    M, J, a, b, kf, kr, cf, cr = C[0, q], C[1, q], C[2, q], C[3, q], C[4, q], C[5, q], \
        C[6, q], C[7, q]
    ktf, ktr, mf, mr = C[8, q], C[9, q], C[10, q], C[11, q]
    s, co = sincos(th)
    d_f = zc + a * s - zf
    d_r = zc - b * s - zr
    dd_f = zcd + a * co * thd - zfd
    dd_r = zcd - b * co * thd - zrd
    F_f = kf * d_f + cf * dd_f
    F_r = kr * d_r + cr * dd_r
    return (s, co, d_f, d_r, dd_f, dd_r,
            (u1 + u2 - F_f - F_r) / M,
            co * (a * (u1 - F_f) - b * (u2 - F_r)) / J,
            (F_f - u1 - ktf * (zf - z01)) / mf,
            (F_r - u2 - ktr * (zr - z02)) / mr)


@_inline
def outputs_row(X, C, uo, R, cols, i, t, q):
    """`model.outputs_into` of vehicle q at step i, written with the whole record row
    (`cols`: the 31 columns of step i, each (G,)); returns the flag: 1.0 when |theta| is
    beyond the bound or a value is not finite (else 0)."""
    zc, th, zf, zr = X[0][q], X[1][q], X[2][q], X[3][q]
    zcd, thd, zfd, zrd = X[4][q], X[5][q], X[6][q], X[7][q]
    z01, z02 = R[i, 0, q], R[i, 1, q]
    s, co, d_f, d_r, dd_f, dd_r, zc_dd, th_dd, _, _ = acc(
        zc, th, zf, zr, zcd, thd, zfd, zrd, uo[0, q], uo[1, q], z01, z02, C, q)
    a, b, ktf, ktr = C[2, q], C[3, q], C[8, q], C[9, q]
    ang_acc = co * th_dd - s * thd * thd
    tyre_f = zf - z01
    tyre_r = zr - z02
    cols[0][i, q] = t   # the column indices are rundata's REC_* (checked at import)
    cols[1][i, q] = z01
    cols[2][i, q] = z02
    cols[3][i, q] = R[i, 2, q]
    cols[4][i, q] = R[i, 3, q]
    cols[5][i, q] = zc_dd
    cols[6][i, q] = th_dd
    cols[7][i, q] = zc + a * s
    cols[8][i, q] = zc - b * s
    cols[9][i, q] = zcd + a * co * thd
    cols[10][i, q] = zcd - b * co * thd
    cols[11][i, q] = zc_dd + a * ang_acc
    cols[12][i, q] = zc_dd - b * ang_acc
    cols[13][i, q] = d_f
    cols[14][i, q] = d_r
    cols[15][i, q] = dd_f
    cols[16][i, q] = dd_r
    cols[17][i, q] = tyre_f
    cols[18][i, q] = tyre_r
    cols[19][i, q] = -ktf * tyre_f
    cols[20][i, q] = -ktr * tyre_r
    cols[21][i, q] = zc
    cols[22][i, q] = th
    cols[23][i, q] = zf
    cols[24][i, q] = zr
    cols[25][i, q] = zcd
    cols[26][i, q] = thd
    cols[27][i, q] = zfd
    cols[28][i, q] = zrd
    # every state and output finite <=> their sum times zero is zero (no branch; an
    # overflowing sum of finite values flags too: the scalar pass then decides)
    total = (zc + th + zf + zr + zcd + thd + zfd + zrd + zc_dd + th_dd + d_f + d_r + dd_f
             + dd_r + ang_acc + tyre_f + tyre_r)
    bad = (abs(th) > POLY_BOUND) | (total * 0.0 != 0.0)
    return 1 if bad else 0


@_inline
def fused(X, XN, C, uo, ua, R, cols, flag, dt, t, i):
    """Step i (time t) of every vehicle, X -> XN (8 rows each): one loop over the vehicles,
    the whole step in its body (outputs, record row, RK4's four stages).  Every row
    written is an array of its own (`cols`, `XN`): declared not to alias, LLVM needs no
    run-time check between them.  Returns the flags or'ed (0: no vehicle flagged)."""
    h2 = 0.5 * dt
    h6 = dt / 6.0
    anyflag = 0
    for q in range(flag.shape[0]):
        bad = outputs_row(X, C, uo, R, cols, i, t, q)
        cols[29][i, q] = ua[0, q]
        cols[30][i, q] = ua[1, q]
        u1, u2, z01, z02 = ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q]
        x0, x1, x2, x3 = X[0][q], X[1][q], X[2][q], X[3][q]
        x4, x5, x6, x7 = X[4][q], X[5][q], X[6][q], X[7][q]
        r = acc(x0, x1, x2, x3, x4, x5, x6, x7, u1, u2, z01, z02, C, q)
        a0, a1, a2, a3 = r[6], r[7], r[8], r[9]
        y0, y1, y2, y3 = x0 + h2 * x4, x1 + h2 * x5, x2 + h2 * x6, x3 + h2 * x7
        y4, y5, y6, y7 = x4 + h2 * a0, x5 + h2 * a1, x6 + h2 * a2, x7 + h2 * a3
        r = acc(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = abs(y1)
        b0, b1, b2, b3 = r[6], r[7], r[8], r[9]
        v0, v1, v2, v3 = y4, y5, y6, y7
        y0, y1, y2, y3 = x0 + h2 * v0, x1 + h2 * v1, x2 + h2 * v2, x3 + h2 * v3
        y4, y5, y6, y7 = x4 + h2 * b0, x5 + h2 * b1, x6 + h2 * b2, x7 + h2 * b3
        r = acc(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        c0, c1, c2_, c3_ = r[6], r[7], r[8], r[9]
        w0, w1, w2, w3 = y4, y5, y6, y7
        y0, y1, y2, y3 = x0 + dt * w0, x1 + dt * w1, x2 + dt * w2, x3 + dt * w3
        y4, y5, y6, y7 = x4 + dt * c0, x5 + dt * c1, x6 + dt * c2_, x7 + dt * c3_
        r = acc(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        XN[0][q] = x0 + h6 * (x4 + 2.0 * (v0 + w0) + y4)
        XN[1][q] = x1 + h6 * (x5 + 2.0 * (v1 + w1) + y5)
        XN[2][q] = x2 + h6 * (x6 + 2.0 * (v2 + w2) + y6)
        XN[3][q] = x3 + h6 * (x7 + 2.0 * (v3 + w3) + y7)
        XN[4][q] = x4 + h6 * (a0 + 2.0 * (b0 + c0) + r[6])
        XN[5][q] = x5 + h6 * (a1 + 2.0 * (b1 + c1) + r[7])
        XN[6][q] = x6 + h6 * (a2 + 2.0 * (b2 + c2_) + r[8])
        XN[7][q] = x7 + h6 * (a3 + 2.0 * (b3 + c3_) + r[9])
        f = bad | (1 if far > POLY_BOUND else 0)
        flag[q] = f
        anyflag |= f
    return anyflag


@_inline
def split(X, XN, C, uo, ua, R, cols, flag, dt, t, i):
    """`fused` as two loops over the vehicles, the outputs and record row, then RK4: where a
    real loop would call each vehicle's controller and gate between them.  The RK4 body is
    `fused`'s, written out again: in a helper inlined by numba (`inline='always'`) LLVM
    did not vectorise it (the reason was not found)."""
    G = flag.shape[0]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for q in range(G):
        flag[q] = outputs_row(X, C, uo, R, cols, i, t, q)
        cols[29][i, q] = ua[0, q]
        cols[30][i, q] = ua[1, q]
    anyflag = 0
    for q in range(G):
        u1, u2, z01, z02 = ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q]
        x0, x1, x2, x3 = X[0][q], X[1][q], X[2][q], X[3][q]
        x4, x5, x6, x7 = X[4][q], X[5][q], X[6][q], X[7][q]
        r = acc(x0, x1, x2, x3, x4, x5, x6, x7, u1, u2, z01, z02, C, q)
        a0, a1, a2, a3 = r[6], r[7], r[8], r[9]
        y0, y1, y2, y3 = x0 + h2 * x4, x1 + h2 * x5, x2 + h2 * x6, x3 + h2 * x7
        y4, y5, y6, y7 = x4 + h2 * a0, x5 + h2 * a1, x6 + h2 * a2, x7 + h2 * a3
        r = acc(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = abs(y1)
        b0, b1, b2, b3 = r[6], r[7], r[8], r[9]
        v0, v1, v2, v3 = y4, y5, y6, y7
        y0, y1, y2, y3 = x0 + h2 * v0, x1 + h2 * v1, x2 + h2 * v2, x3 + h2 * v3
        y4, y5, y6, y7 = x4 + h2 * b0, x5 + h2 * b1, x6 + h2 * b2, x7 + h2 * b3
        r = acc(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        c0, c1, c2_, c3_ = r[6], r[7], r[8], r[9]
        w0, w1, w2, w3 = y4, y5, y6, y7
        y0, y1, y2, y3 = x0 + dt * w0, x1 + dt * w1, x2 + dt * w2, x3 + dt * w3
        y4, y5, y6, y7 = x4 + dt * c0, x5 + dt * c1, x6 + dt * c2_, x7 + dt * c3_
        r = acc(y0, y1, y2, y3, y4, y5, y6, y7, u1, u2, z01, z02, C, q)
        far = max(far, abs(y1))
        XN[0][q] = x0 + h6 * (x4 + 2.0 * (v0 + w0) + y4)
        XN[1][q] = x1 + h6 * (x5 + 2.0 * (v1 + w1) + y5)
        XN[2][q] = x2 + h6 * (x6 + 2.0 * (v2 + w2) + y6)
        XN[3][q] = x3 + h6 * (x7 + 2.0 * (v3 + w3) + y7)
        XN[4][q] = x4 + h6 * (a0 + 2.0 * (b0 + c0) + r[6])
        XN[5][q] = x5 + h6 * (a1 + 2.0 * (b1 + c1) + r[7])
        XN[6][q] = x6 + h6 * (a2 + 2.0 * (b2 + c2_) + r[8])
        XN[7][q] = x7 + h6 * (a3 + 2.0 * (b3 + c3_) + r[9])
        f = flag[q] | (1 if far > POLY_BOUND else 0)
        flag[q] = f
        anyflag |= f
    return anyflag


@_inline
def stage(y0, y1, y2, y3, y4, y5, y6, y7, X, k, s, h, C, ua, R, i, flag, q):
    """One RK4 stage of vehicle q at state y: its derivatives into `k` (8 cols), and
    when `s` is not None the next stage's state X + h k into `s` (8 cols)."""
    r = acc(y0, y1, y2, y3, y4, y5, y6, y7, ua[0, q], ua[1, q], R[i, 0, q], R[i, 1, q], C, q)
    flag[q] = flag[q] | (1 if abs(y1) > POLY_BOUND else 0)
    k[0][q], k[1][q], k[2][q], k[3][q] = y4, y5, y6, y7
    k[4][q], k[5][q], k[6][q], k[7][q] = r[6], r[7], r[8], r[9]
    if s is not None:
        s[0][q], s[1][q] = X[0][q] + h * y4, X[1][q] + h * y5
        s[2][q], s[3][q] = X[2][q] + h * y6, X[3][q] + h * y7
        s[4][q], s[5][q] = X[4][q] + h * r[6], X[5][q] + h * r[7]
        s[6][q], s[7][q] = X[6][q] + h * r[8], X[7][q] + h * r[9]


@_inline
def staged(X, XN, C, uo, ua, R, cols, flag, sa, sb, k1, k2, k3, k4, dt, t, i):
    """`fused`'s arithmetic, one loop over the vehicles per evaluation: the outputs, then
    each RK4 stage, its state (sa, sb: 8 cols each, in turn) and derivatives (k1..k4)
    stored between the loops."""
    G = flag.shape[0]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for q in range(G):
        flag[q] = outputs_row(X, C, uo, R, cols, i, t, q)
        cols[29][i, q] = ua[0, q]
        cols[30][i, q] = ua[1, q]
    for q in range(G):
        stage(X[0][q], X[1][q], X[2][q], X[3][q], X[4][q], X[5][q], X[6][q], X[7][q],
              X, k1, sa, h2, C, ua, R, i, flag, q)
    for q in range(G):
        stage(sa[0][q], sa[1][q], sa[2][q], sa[3][q], sa[4][q], sa[5][q], sa[6][q],
              sa[7][q], X, k2, sb, h2, C, ua, R, i, flag, q)
    for q in range(G):
        stage(sb[0][q], sb[1][q], sb[2][q], sb[3][q], sb[4][q], sb[5][q], sb[6][q],
              sb[7][q], X, k3, sa, dt, C, ua, R, i, flag, q)
    for q in range(G):
        stage(sa[0][q], sa[1][q], sa[2][q], sa[3][q], sa[4][q], sa[5][q], sa[6][q],
              sa[7][q], X, k4, None, dt, C, ua, R, i, flag, q)
    anyflag = 0
    for q in range(G):
        for m in range(NSTATES):
            XN[m][q] = X[m][q] + h6 * (k1[m][q] + 2.0 * (k2[m][q] + k3[m][q]) + k4[m][q])
        anyflag |= flag[q]
    return anyflag


@_jit
def scalar_pass(X, XN, C, uo, ua, R, cols, flag, dt, i, steps, code):
    """After step i's vector loop (X the state before it, XN after): each flagged vehicle's
    step again with today's kernels (libm), as `graph.vehicle_block` does it."""
    w, out, xn = np.empty(4), np.empty(NOUTPUTS), np.empty(NSTATES)
    stages, x, cq = np.empty((4, NSTATES)), np.empty(NSTATES), np.empty(12)
    for q in range(flag.shape[0]):
        if flag[q] == 0:
            continue
        if code[q] >= 0:   # stopped earlier: its state stays where it stopped
            for j in range(NSTATES):
                XN[j][q] = X[j][q]
            continue
        for j in range(NSTATES):
            x[j] = X[j][q]
        for j in range(12):
            cq[j] = C[j, q]
        stop = -1
        for j in range(NSTATES):
            if stop < 0 and not math.isfinite(x[j]):
                stop = j
        w[0], w[1], w[2], w[3] = uo[0, q], uo[1, q], R[i, 0, q], R[i, 1, q]
        if stop < 0:
            outputs_into(x, w, cq, out)
            for j in range(NOUTPUTS):
                if stop < 0 and not math.isfinite(out[j]):
                    stop = NSTATES + j
        if stop >= 0:
            steps[q] = i
            code[q] = stop
            for j in range(NSTATES):
                XN[j][q] = X[j][q]
            continue
        for j in range(NOUTPUTS):
            cols[REC_OUTPUTS + j][i, q] = out[j]
        w[0], w[1] = ua[0, q], ua[1, q]
        rk4_halfcar_into(x, w, cq, dt, xn, stages)
        for j in range(NSTATES):
            XN[j][q] = xn[j]


@_jit
def rows8(G):
    """Eight new rows (G,): a state or a stage as arrays of their own."""
    return (np.empty(G), np.empty(G), np.empty(G), np.empty(G), np.empty(G), np.empty(G),
            np.empty(G), np.empty(G))


@_vec
def fused_block(A, B, C, uo, ua, R, cols, flag, dt, k0, n, steps, code):
    """`fused` for steps 0..n-1, the state ping-ponging between A and B (both 8 rows),
    each step followed by the scalar pass when a vehicle is flagged; one call a block, so
    the arrays' references are taken once (not 47 a step)."""
    for i in range(0, n, 2):
        if fused(A, B, C, uo, ua, R, cols, flag, dt, (k0 + i) * dt, i):
            scalar_pass(A, B, C, uo, ua, R, cols, flag, dt, i, steps, code)
        if i + 1 < n:
            if fused(B, A, C, uo, ua, R, cols, flag, dt, (k0 + i + 1) * dt, i + 1):
                scalar_pass(B, A, C, uo, ua, R, cols, flag, dt, i + 1, steps, code)


@_vec
def split_block(A, B, C, uo, ua, R, cols, flag, dt, k0, n, steps, code):
    """`fused_block` with `split`."""
    for i in range(0, n, 2):
        if split(A, B, C, uo, ua, R, cols, flag, dt, (k0 + i) * dt, i):
            scalar_pass(A, B, C, uo, ua, R, cols, flag, dt, i, steps, code)
        if i + 1 < n:
            if split(B, A, C, uo, ua, R, cols, flag, dt, (k0 + i + 1) * dt, i + 1):
                scalar_pass(B, A, C, uo, ua, R, cols, flag, dt, i + 1, steps, code)


@_vec
def staged_block(A, B, C, uo, ua, R, cols, flag, sa, sb, k1, k2, k3, k4, dt, k0, n, steps,
                 code):
    """`fused_block` with `staged`."""
    for i in range(0, n, 2):
        if staged(A, B, C, uo, ua, R, cols, flag, sa, sb, k1, k2, k3, k4, dt, (k0 + i) * dt,
                  i):
            scalar_pass(A, B, C, uo, ua, R, cols, flag, dt, i, steps, code)
        if i + 1 < n:
            if staged(B, A, C, uo, ua, R, cols, flag, sa, sb, k1, k2, k3, k4, dt,
                      (k0 + i + 1) * dt, i + 1):
                scalar_pass(B, A, C, uo, ua, R, cols, flag, dt, i + 1, steps, code)


@_jit
def _start(X, steps, code, n):
    """The state as eight rows of its own (and a second set), steps and codes reset."""
    G = X.shape[1]
    A, B = rows8(G), rows8(G)
    for j in range(NSTATES):
        for q in range(G):
            A[j][q] = X[j, q]
    for q in range(G):
        steps[q] = n
        code[q] = -1
    return A, B



@_jit
def _finish(X, A, B, n):
    last = A if n % 2 == 0 else B
    for j in range(NSTATES):
        for q in range(X.shape[1]):
            X[j, q] = last[j][q]



@_jit
def block_fused(X, C, uo, ua, R, cols, dt, k0, n, steps, code):
    """The closed passive loop of every vehicle over rows 0..n-1 of `R`, `fused`: `X` (8, G)
    advanced in place, `cols` the 31 record columns (n, G) written; per vehicle ``steps``
    done and the non-finite ``code`` (-1, or as `graph.vehicle_block`)."""
    A, B = _start(X, steps, code, n)
    fused_block(A, B, C, uo, ua, R, cols, np.zeros(X.shape[1], dtype=np.int64), dt, k0, n,
                steps, code)
    _finish(X, A, B, n)



@_jit
def block_split(X, C, uo, ua, R, cols, dt, k0, n, steps, code):
    """`block_fused` with `split`."""
    A, B = _start(X, steps, code, n)
    split_block(A, B, C, uo, ua, R, cols, np.zeros(X.shape[1], dtype=np.int64), dt, k0, n,
                steps, code)
    _finish(X, A, B, n)


@_jit
def block_staged(X, C, uo, ua, R, cols, dt, k0, n, steps, code):
    """`block_fused` with `staged`."""
    G = X.shape[1]
    A, B = _start(X, steps, code, n)
    sa, sb, k1, k2, k3, k4 = rows8(G), rows8(G), rows8(G), rows8(G), rows8(G), rows8(G)
    staged_block(A, B, C, uo, ua, R, cols, np.zeros(G, dtype=np.int64), sa, sb, k1, k2, k3, k4,
                 dt, k0, n, steps, code)
    _finish(X, A, B, n)


BLOCKS = (block_fused, block_staged, block_split)
"""The three loop orders: 0 fused, 1 staged, 2 split."""
ORDERS = ('fused', 'staged', 'split')


def record_columns(n: int, g: int, stagger: int = 8) -> tuple:
    """The 31 record columns (n, G), views of one array, each `stagger` doubles (a cache line)
    further from the last than its size: columns that all began at one offset in their pages
    (large allocations are page-aligned) would put the 31 store streams in one cache set.
    Measured here: no difference against 31 arrays of their own (`bench_simd_plant.simd_ns`
    with ``stagger=False``); kept so that the layout does not depend on the allocator."""
    size = n * g + stagger
    flat = np.empty(RECORD_WIDTH * size)
    return tuple(flat[j * size:j * size + n * g].reshape(n, g) for j in range(RECORD_WIDTH))


def run_simd(x, c, road, dt, order: int = 0):
    """The block of `order` on vehicles given as rows: x (G, 8), c (G, 12), road (G, n, 4);
    returns (states after (G, 8), record rows (G, n, 31) as `graph.run_block` writes them,
    steps (G,), codes (G,))."""
    g, n = x.shape[0], road.shape[1]
    X = np.ascontiguousarray(x.T)
    C = np.ascontiguousarray(c.T)
    R = np.ascontiguousarray(road.transpose(1, 2, 0))
    cols = record_columns(n, g)
    cols[0][...] = 0.0
    zero = np.zeros((2, g))
    steps, code = np.empty(g, dtype=np.int64), np.empty(g, dtype=np.int64)
    BLOCKS[order](X, C, zero, zero.copy(), R, cols, dt, 0, n, steps, code)
    return X.T.copy(), np.stack(cols, axis=-1).transpose(1, 0, 2).copy(), steps, code


def fresh(kernel, error_model: str = 'numpy'):
    """`kernel` (a vector block) compiled again, not cached (numba shows no assembly of cached
    code), with `error_model`: 'python', numba's default, checks every division for zero
    (``ZeroDivisionError``), the inlined helpers' divisions included."""
    return numba.njit(error_model=error_model, boundscheck=False, noalias=True)(kernel.py_func)
