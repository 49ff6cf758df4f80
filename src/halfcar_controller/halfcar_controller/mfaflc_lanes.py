"""MFAFLC across vehicles: `mfaflc.mfaflc_step`'s arithmetic with the vehicle index innermost,
so that the compiler runs eight vehicles' laws in one AVX-512 register (docs/kernels.md,
"MFAFLC across vehicles").

A step of the scalar kernel is one long dependency chain (measurement, ESO, surface, the
grades' exponentials, their normalisation, the rule sums, the law, the adaptive law): at a
vehicle at a time the core waits on it.  Here the called vehicles' fixed state and
parameters are columns, ``ST`` (S_FIXED rows of `LP`) and ``PT`` (P_FIXED, columns), and a
step is three loops across vehicles with the GL sums between, per vehicle (`lanes_gl`: each
is already a vector loop of its own); each of the three compiles on its own (the tests read
its assembly) and is inlined into `loop.vector_block`:

1. `lanes_front`: the ESO, the travel reference, e, v and sig(e)^a with its low-pass;
2. `lanes_gl`: the GL sums of orders lambda - 1 and lambda (`pgl_push`, `next_order`);
3. `lanes_grades`, then `lanes_back`: the 20 grades (`fuzzy.exp_neg`, libm again for an
   argument outside its domain, as `fuzzy.exp_into`), their normalisation, psi, f_hat, the
   base law, saturation and the adaptive law.

The same operations in the same order as `mfaflc_step`, so each vehicle gets its bits.  A
vehicle the loops do not cover (its first step, which initialises and prefills; an
exponent a != 1, which takes `pow`; the suspension inputs) is stepped by `mfaflc_step` on
its row, which `to_row` / `from_row` keep in step with its column; so is every vehicle of
a call of one or two (`columns`).  The work rows ``W`` (W_ROWS of `LP`) carry nothing from
one step to the next.

Each loop across vehicles is innermost and holds straight-line code or loops of five that the
compiler unrolls; the loops over rules and grades are around it.  So the three are short for
numba: written out as 25 rules per vehicle in helpers inlined by numba (``inline='always'``),
they took minutes to compile (docs/kernels.md, "Compile time").
"""

from __future__ import annotations

import math

from halfcar_plant.jit import kernel

from halfcar_controller.fuzzy import EXP_LOW, exp_neg
from halfcar_controller.gl_partitioned import pgl_push
from halfcar_controller.mfaflc import P_FIXED, S_FIXED, S_WORK, next_order

W_E, W_V, W_SIG, W_D, W_GR, W_U, W_GAIN, W_DECAY, W_F, W_X = 0, 2, 4, 6, 10, 30, 32, 34, 36, 38
"""Rows of ``W``: e (2), v (2), sig (2), the GL derivatives (4: order lambda - 1 front, rear,
then order lambda), the grades (20: front x1's 5, x2's 5, then rear), u (2), the adaptive
law's gain and decay (2 each), f_hat (2), the grades' inputs (4: front x1, x2, rear)."""
W_ROWS = 42
LP = 16
"""Columns of ``ST`` and ``W`` at most: each is a flat array of rows of LP, ``ST[k * LP + q]``
row k of column q.  The rows' distance a constant, the compiler sees that a store to one row
does not reach another (with the row length a run-time value it wanted a run-time check for
each pair, and gave up); a call's vehicles beyond LP are stepped by `mfaflc_step`."""
IDLE, SCALAR, SCALAR_FIRST, LANES = 0, 1, 2, 3
"""How a step takes vehicle q (``how[q]``): not at all (stopped or done), by `mfaflc_step`
on its row (not `covered`), by `mfaflc_step` on its row made from its column (its first
step: the column is made from the row after the loops), by the loops."""


@kernel(inline=True)
def covered(PT, q):
    """Whether the loops step vehicle q (exponent a = 1, the error inputs); its first step
    is `mfaflc_step`'s whatever this says."""
    return PT[6, q] == 1.0 and PT[42, q] == 0.0


@kernel(inline=True)
def to_row(ST, q, s):
    """Vehicle q's column into its state row `s` (before `mfaflc_step` steps it)."""
    for v in range(S_FIXED):
        s[v] = ST[v * LP + q]


@kernel(inline=True)
def from_row(ST, q, s):
    """Vehicle q's state row `s` into its column (after `mfaflc_step` stepped it)."""
    for v in range(S_FIXED):
        ST[v * LP + q] = s[v]


@kernel(inline=True)
def eso_sum(PT, ST, q, i, c):
    """One of `eso.eso_step`'s sums of loop i of column q (its row of the ESO matrix at
    ``PT[c:c + 5]``), term by term in its order."""
    a = 0.0
    a += PT[c, q] * ST[(5 + i) * LP + q]
    a += PT[c + 1, q] * ST[(7 + i) * LP + q]
    a += PT[c + 2, q] * ST[(9 + i) * LP + q]
    a += PT[c + 3, q] * ST[(11 + i) * LP + q]
    a += PT[c + 4, q] * ST[(13 + i) * LP + q]
    return a


@kernel(inline=True)
def corner_front(ST, W, q, i, e, v, moved, r_e, r_v, lp):
    """e, v and sig of loop i: the travel reference added when it moved, the low-pass."""
    if moved:
        e = e + r_e
        v += r_v
    sig = e
    if lp != 1.0:
        f = ST[(15 + i) * LP + q]
        f += lp * (sig - f)
        ST[(15 + i) * LP + q] = f
        sig = f
    W[(W_E + i) * LP + q] = e
    W[(W_V + i) * LP + q] = v
    W[(W_SIG + i) * LP + q] = sig


@kernel(inline=True, vector=True, nrt=False)
def lanes_front(PT, ST, W, G, vel0, vel1, defl0, defl1, rate0, rate1):
    """ESO (`eso.eso_step`, not the first step), travel reference (`pid.travel_values`), e,
    v and sig = e (a = 1) through the low-pass, of every column, from the outputs' rows it
    reads (`model.OUTPUT_NAMES`: corner_vel, deflection, deflection_rate; rows 4, 5, 8 to 11
    of ``Y``, the measurement m of `mfaflc_step` is ``Y[2:12]``: passed one by one, a call
    with all 16 rows cost 6 ns a vehicle-step).  Straight-line code per column: the loop
    across columns is the one the compiler vectorises."""
    for q in range(G):
        y0, y1 = vel0[q], vel1[q]
        u0 = ST[1 * LP + q] - ST[22 * LP + q]
        u1 = ST[2 * LP + q] - ST[23 * LP + q]
        ST[11 * LP + q], ST[12 * LP + q] = ST[13 * LP + q], ST[14 * LP + q]
        ST[13 * LP + q], ST[14 * LP + q] = y0, y1
        ST[9 * LP + q], ST[10 * LP + q] = u0, u1
        a0, b0 = eso_sum(PT, ST, q, 0, 32), eso_sum(PT, ST, q, 0, 37)
        a1, b1 = eso_sum(PT, ST, q, 1, 32), eso_sum(PT, ST, q, 1, 37)
        ST[5 * LP + q], ST[7 * LP + q] = a0, b0
        ST[6 * LP + q], ST[8 * LP + q] = a1, b1
        # travel_values, without its early returns
        start, rate = PT[3, q], PT[4, q]
        d0, d1 = defl0[q], defl1[q]
        inside = (max(d0, d1) <= start) & (min(d0, d1) >= -start)
        moved = (PT[2, q] != 0.0) & (not inside)
        excess0 = max(d0 - start, 0.0) + min(d0 + start, 0.0)
        excess1 = max(d1 - start, 0.0) + min(d1 + start, 0.0)
        r2 = -rate * (rate0[q] if excess0 != 0.0 else 0.0)
        r3 = -rate * (rate1[q] if excess1 != 0.0 else 0.0)
        lp = PT[13, q]
        corner_front(ST, W, q, 0, -y0, -b0, moved, -rate * excess0, r2, lp)
        corner_front(ST, W, q, 1, -y1, -b1, moved, -rate * excess1, r3, lp)


@kernel(nrt=False)
def lanes_gl(p, s, W, q, two, four):
    """The GL sums of vehicle q (parameter row `p`, state row `s`: `mfaflc_step`'s) from
    its ``W`` column: `pgl_push` (order lambda - 1) and `next_order` (order lambda);
    `two`, `four` work arrays."""
    ring = s.shape[0] - S_WORK - (3 + 2 * int(p[21]))
    two[0] = W[W_SIG * LP + q]
    two[1] = W[(W_SIG + 1) * LP + q]
    pgl_push(p[P_FIXED:], s[S_FIXED:ring], two, four[0:2])
    next_order(s[ring:s.shape[0] - S_WORK], two, four, p[44], p[45])
    for v in range(4):
        W[(W_D + v) * LP + q] = four[v]


@kernel(inline=True)
def grade_exponent(PT, q, j, c, x):
    """`fuzzy.grade_arguments` of grade c of input j of column q: ``-(clamp(x g) - cg)^2``.
    Inputs j = 0, 1 are x1 and e of the front loop, 2, 3 the rear's; an x1 takes its scale,
    clamp and scaled centres from ``PT[15]``, ``PT[17]``, ``PT[19]``, ``PT[22:27]``, an e
    from ``PT[16]``, ``PT[18]``, ``PT[20]``, ``PT[27:32]``."""
    e = j % 2
    d = min(max(x * PT[15 + e, q], PT[17 + e, q]), PT[19 + e, q]) - PT[22 + 5 * e + c, q]
    return -(d * d)


@kernel(inline=True, vector=True, nrt=False)
def lanes_grades(PT, ST, W, G, how):
    """The 20 grades of every column into ``W[W_GR:]`` (`exp_neg`; an argument outside
    its domain gets libm, as in `fuzzy.exp_into`, in the columns with ``how[q] == LANES``: the
    vehicles, ``q < how.shape[0] <= G``); returns whether any column had one.  The inputs
    first into ``W[W_X:]``; then a loop across columns for each grade."""
    w = (G >> 3) << 3   # = G (`columns`): so the compiler knows it is a multiple of 8
    for q in range(w):
        W[W_X * LP + q] = ST[3 * LP + q]
        W[(W_X + 1) * LP + q] = W[W_E * LP + q]
        W[(W_X + 2) * LP + q] = ST[4 * LP + q]
        W[(W_X + 3) * LP + q] = W[(W_E + 1) * LP + q]
    outside = 0
    for j in range(4):
        for q in range(w):
            x = W[(W_X + j) * LP + q]
            for c in range(5):
                a = grade_exponent(PT, q, j, c, x)
                ok = (a >= EXP_LOW) & (a <= 0.0)
                W[(W_GR + 5 * j + c) * LP + q] = exp_neg(a if ok else 0.0)
                outside |= 0 if ok else 1
    if outside:
        for q in range(how.shape[0]):   # the vehicles, not the padding columns
            if how[q] != LANES:
                continue
            for j in range(4):
                for c in range(5):
                    a = grade_exponent(PT, q, j, c, W[(W_X + j) * LP + q])
                    if not (a >= EXP_LOW and a <= 0.0):
                        W[(W_GR + 5 * j + c) * LP + q] = math.exp(a)
    return outside != 0


@kernel(inline=True)
def normalise_column(W, r, q):
    """`fuzzy.normalise_grades` of the five grades of column q in rows r to r + 4 of ``W``."""
    total = 0.0
    total += W[r * LP + q]
    total += W[(r + 1) * LP + q]
    total += W[(r + 2) * LP + q]
    total += W[(r + 3) * LP + q]
    total += W[(r + 4) * LP + q]
    inv = 1.0 / total
    W[r * LP + q] *= inv
    W[(r + 1) * LP + q] *= inv
    W[(r + 2) * LP + q] *= inv
    W[(r + 3) * LP + q] *= inv
    W[(r + 4) * LP + q] *= inv


@kernel(inline=True)
def psi_of(W, o, l1, l2, q):
    """psi of rule (l1, l2) of the loop whose grades start at ``W[W_GR + o]``."""
    return (W[(W_GR + o + l1) * LP + q] * W[(W_GR + o + 5 + l2) * LP + q]
            - W[(W_GR + o + 4 - l1) * LP + q] * W[(W_GR + o + 9 - l2) * LP + q])


@kernel(inline=True)
def corner_law(PT, ST, W, q, i, f_hat, dt):
    """The base law and saturation of loop i of column q (`mfaflc_step`'s per-corner part
    before `adaptive_law`); the adaptation's gain and decay into ``W[W_GAIN + i]``,
    ``W[W_DECAY + i]``."""
    inv_alpha, lim, kk = PT[0, q], PT[1, q], PT[5, q]
    e = W[(W_E + i) * LP + q]
    si = e + kk * W[(W_D + i) * LP + q]
    sat = min(max(si * PT[9, q], -1.0), 1.0)
    vi = W[(W_V + i) * LP + q]
    vi += kk * W[(W_D + 2 + i) * LP + q]
    vi += PT[7, q] * si
    vi += PT[8, q] * sat
    u_f = f_hat * inv_alpha
    ui = vi * inv_alpha + u_f
    ST[(3 + i) * LP + q] = ST[(3 + i) * LP + q] + (e - PT[14, q] * ST[(3 + i) * LP + q]) * dt
    gain = PT[12, q] * si
    if abs(ui) > lim:
        if si * ui > 0.0:   # saturated in the direction s asks for: freeze
            gain = 0.0
        ui = min(max(ui, -lim), lim)
    ST[(1 + i) * LP + q] = ui
    ST[(18 + i) * LP + q] = si
    ST[(20 + i) * LP + q] = f_hat
    ST[(22 + i) * LP + q] = u_f
    W[(W_U + i) * LP + q] = ui
    W[(W_GAIN + i) * LP + q] = gain
    W[(W_DECAY + i) * LP + q] = 1.0 - PT[11, q] * abs(si)


@kernel(inline=True)
def rule_row(W, ST, o, t, l1, f, q):
    """`f` plus theta times psi of the five rules (l1, 0..4) of the loop whose grades start
    at ``W[W_GR + o]`` and consequents at ``ST[t]``, in `mfaflc_step`'s order."""
    k = t + 5 * l1
    for l2 in range(5):
        f += ST[(k + l2) * LP + q] * psi_of(W, o, l1, l2, q)
    return f


@kernel(inline=True)
def adapt_one(ST, k, psi, gain, decay, theta_max, q):
    """`mfaflc.adaptive_law` of one consequent ``ST[k * LP + q]``."""
    th = ST[k * LP + q] * decay   # mfaflc.adaptive_law skips decay == 1: the same bits
    th += gain * psi
    ST[k * LP + q] = max(min(th, theta_max), -theta_max)


@kernel(inline=True)
def adapt_row(W, ST, o, t, l1, gain, decay, theta_max, q):
    """`adapt_one` of the five consequents of rules (l1, 0..4) (`rule_row`'s)."""
    k = t + 5 * l1
    for l2 in range(5):
        adapt_one(ST, k + l2, psi_of(W, o, l1, l2, q), gain, decay, theta_max, q)


@kernel(inline=True, vector=True, nrt=False)
def lanes_back(PT, ST, W, G, dt):
    """The grades normalised (`fuzzy.normalise_grades`), psi and f_hat, the base law, the
    saturation and the adaptive law (`mfaflc.adaptive_law`) of every column; the force
    into ``W[W_U:]`` and the state as `mfaflc_step` leaves it.  Each sum in `mfaflc_step`'s
    order; the loops across columns innermost, with nothing in them but straight-line code
    and loops of five the compiler unrolls (a row of rules: `rule_row`, `adapt_row`)."""
    w = (G >> 3) << 3   # = G (`columns`): so the compiler knows it is a multiple of 8
    for q in range(w):
        normalise_column(W, W_GR, q)
        normalise_column(W, W_GR + 5, q)
        normalise_column(W, W_GR + 10, q)
        normalise_column(W, W_GR + 15, q)
    for i in range(2):   # f_hat of loop i: its 25 rules, row by row, into W[W_F + i]
        f_hat = (W_F + i) * LP
        for q in range(w):
            W[f_hat + q] = 0.0
        for l1 in range(5):
            for q in range(w):
                W[f_hat + q] = rule_row(W, ST, 10 * i, 24 + 25 * i, l1, W[f_hat + q], q)
    for q in range(w):
        corner_law(PT, ST, W, q, 0, W[W_F * LP + q], dt)
        corner_law(PT, ST, W, q, 1, W[(W_F + 1) * LP + q], dt)
    for i in range(2):
        gain, decay = (W_GAIN + i) * LP, (W_DECAY + i) * LP
        for l1 in range(5):
            for q in range(w):
                adapt_row(W, ST, 10 * i, 24 + 25 * i, l1, W[gain + q], W[decay + q], PT[10, q],
                          q)


@kernel(inline=True)
def lanes_step(cp, cs, lanes, PT, ST, Y, W, U, how, dt, two, four):
    """One step of the columns: `lanes_front`, `lanes_gl` of each vehicle with ``how[q] ==
    LANES``, `lanes_grades`, `lanes_back`; the force of those vehicles into ``U`` (2, G), and
    the column of each SCALAR_FIRST vehicle made from its row, which `mfaflc_step` stepped."""
    G = PT.shape[1]   # the columns, padding included: the loops run over them all
    n = lanes.shape[0]   # the vehicles: `how`, `U` and `lanes` have n entries, no more
    lanes_front(PT, ST, W, G, Y[4], Y[5], Y[8], Y[9], Y[10], Y[11])
    for q in range(n):
        if how[q] == LANES:
            lanes_gl(cp[lanes[q]], cs[lanes[q]], W, q, two, four)
    lanes_grades(PT, ST, W, G, how)
    lanes_back(PT, ST, W, G, dt)
    for q in range(n):
        if how[q] == LANES:
            U[0, q] = W[W_U * LP + q]
            U[1, q] = W[(W_U + 1) * LP + q]
        elif how[q] == SCALAR_FIRST:
            from_row(ST, q, cs[lanes[q]])


@kernel(inline=True)
def columns_in(cp, cs, lanes, PT, ST, cov):
    """The columns of the called vehicles from their rows, ``cov[q]`` whether `covered`, when
    the loops take them (`columns`: else every ``cov[q]`` is 0); the padding columns up to
    ``PT.shape[1]`` a car at rest, which stays exactly at rest (no subnormal arithmetic):
    column 0's parameters, a zero state marked initialised, zero measurements."""
    G = lanes.shape[0]
    if PT.shape[1] == 0:
        for q in range(G):
            cov[q] = 0
        return
    for q in range(G):
        j = lanes[q]
        for v in range(P_FIXED):
            PT[v, q] = cp[j, v]
        from_row(ST, q, cs[j])
        cov[q] = 1 if covered(PT, q) else 0
    for q in range(G, PT.shape[1]):
        for v in range(P_FIXED):
            PT[v, q] = PT[v, 0]
        for v in range(S_FIXED):
            ST[v * LP + q] = 0.0
        ST[q] = 1.0


def columns(G: int) -> int:
    """Columns of a call of G vehicles: G padded to whole registers of 8 (`lanes_step` runs
    its loops over them all: no scalar remainder, 18-42 ns a vehicle-step in the vector body
    against ~300 in the remainder), or 0 where `mfaflc_step` steps each vehicle: one or two
    vehicles (a register of 8 then costs more than their scalar steps), or more than `LP`."""
    return 0 if G < 3 or G > LP else (G + 7) // 8 * 8


_columns = kernel(columns)   # its compiled copy, for `graph.run_block`


@kernel(inline=True)
def columns_out(cs, lanes, ST, cov, saved):
    """The columns of the covered vehicles back into their rows, but of those saved when
    they stopped (their columns went on with the loops)."""
    for q in range(lanes.shape[0]):
        if cov[q] and not saved[q]:
            to_row(ST, q, cs[lanes[q]])
