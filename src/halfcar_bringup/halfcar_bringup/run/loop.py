"""The compiled closed loop of the embedded graph: a block of steps for a slice of a batch.

`run_block` makes the vehicles' columns and calls `vector_block`, which runs the plant
across vehicles (`halfcar_plant.lanes`) and each vehicle's controller (`controller_step`;
MFAFLC's law across vehicles too, `halfcar_controller.mfaflc_lanes`), command gate and
record row between; with a study's metrics windows it also takes their
statistics part by part while the record rows are in the caches (`window_pass.rows_pass`).
`graph` is its one caller (docs/kernels.md, "The batched loop").
"""

from __future__ import annotations

import numpy as np

from halfcar_controller.ipid import ipid_step
from halfcar_controller.mfaflc import P_FIXED, S_FIXED, mfaflc_step
from halfcar_controller.mfaflc_lanes import (IDLE, LANES, LP, SCALAR, SCALAR_FIRST, W_ROWS,
                                             _columns, columns_in, columns_out, lanes_step,
                                             to_row)
from halfcar_controller.pid import pid_step
from halfcar_controller.policy import policy_step
from halfcar_controller.skyhook import sky_step
from halfcar_controller.statespace import statespace_step
from halfcar_plant.jit import kernel
from halfcar_plant.lanes import (copy_lanes, outputs_lanes, redo_outputs, redo_rk4, rk4_lanes,
                                 rows8, rows16)
from halfcar_plant.model import NOUTPUTS, NSTATES
from halfcar_plant.plant import gate_accept, gate_command
from halfcar_plant.rundata import REC_FORCE, REC_OUTPUTS, REC_ROAD, REC_STATE, REC_T

from halfcar_bringup.metrics.window_pass import PASS_COLUMNS, rows_pass

_PASS_OUTPUTS = tuple(c - REC_OUTPUTS for c in PASS_COLUMNS if REC_OUTPUTS <= c < REC_STATE)
_PASS_STATES = tuple(c - REC_STATE for c in PASS_COLUMNS if REC_STATE <= c < REC_FORCE)
"""The outputs and states of the record columns `rows_pass` reads (the forces besides)."""

VECTOR_WORK = 6 + 6 * NSTATES + NOUTPUTS
"""Scalars of `vector_block`'s work array: u (2), x, w (4), outputs, x next, RK4 stages (4 x 8)."""


@kernel(nrt=False)
def controller_step(kind, p, s, m, dt, u):
    """Dispatch to the controller kernel of `kind` (0 passive, 1 PID, 2 iPID, 3 MFAFLC,
    4 linear state-space: LQR, LQG, H-infinity; 5 skyhook, groundhook, hybrid; 6 a policy)."""
    if kind == 1:
        pid_step(p, s, m, dt, u)
    elif kind == 2:
        ipid_step(p, s, m, dt, u)
    elif kind == 3:
        mfaflc_step(p, s, m, dt, u)
    elif kind == 4:
        statespace_step(p, s, m, dt, u)
    elif kind == 5:
        sky_step(p, s, m, dt, u)
    elif kind == 6:   # a policy file (halfcar_controller.policy)
        policy_step(p, s, m, dt, u)
    else:
        u[0] = 0.0
        u[1] = 0.0


@kernel(nogil=True, vector=True, nrt=False)
def vector_block(kind, cp, cs, c, g, k0, timeout, force_limit, lanes, count, C, X, XN, Y, ua,
                 R, dt, rec, events, flag, m, work, result, i0, i1, PT, ST, W, U, how, cov,
                 saved, two, four, full):
    """The closed loop of the vehicles ``lanes`` (G,) of a batch over steps i0 <= i < i1 of a
    block, in one call without the GIL; `result` (G, 2) = (steps done, non-finite code) per
    vehicle, (count, -1) before the block's first step.

    Per step k (t = k dt): the outputs of every vehicle at t with the force of the last
    step (`lanes.outputs_lanes`, across vehicles), then per vehicle its controller
    (`controller_step`; MFAFLC's across vehicles), command gate (`gate_accept`,
    `gate_command`) and record row, then RK4 with the road sample held (`lanes.rk4_lanes`,
    across vehicles).  A vehicle flagged
    by either loop has that part done again by the scalar kernels (`lanes.redo_*`).

    Batch rows (one per vehicle of the batch, ``lanes[q]`` that of called vehicle q):
    controller parameters `cp` (N, P) and state `cs` (N, S), coefficients `c` (N, 12), gate
    states `g` (N, 5), first step `k0`, `timeout`, `force_limit` (N,).  Called vehicles
    (columns q): ``count[q]`` steps, coefficients `C` (12, G), state `X` (8 rows (G,),
    advanced in place; `XN` the same, work), `ua` (2, G) the applied force (advanced), road
    rows `R` (at least i1 - i0, 4, G: row i - i0 that of step i); row i - i0 of ``rec[q]``
    (at least i1 - i0 rows of RECORD_WIDTH) receives the RunData row of step i,
    ``events[q, i]`` is 1 when the watchdog trips there, 2 when it recovers, else 0.
    The code is -1, or j < 8 for a non-finite state x[j], or 8 + j for a non-finite output
    j; that step is not recorded and the vehicle's state stays where it stopped.  `Y` (16
    rows, at least G long), `flag` (G,), `m` (10,): work arrays.

    MFAFLC (kind 3) steps the vehicles ``cov[q]`` across vehicles (`mfaflc_lanes.lanes_step`,
    its columns `PT`, `ST`, work rows `W`, ``two``, ``four``) but on their first step, and
    the others by `controller_step`, on their rows: ``how[q]`` says which this step; `U`
    (2, G) holds the forces; ``saved[q]`` is 1 once a stopped vehicle's column is in its row
    (`run_block` puts the others' back).

    `full` 0 (a study's call, its metrics taken inside the loop) writes of each record row
    only the columns `window_pass.rows_pass` reads (`PASS_COLUMNS`: 11 of 31 stores).
    """
    G = lanes.shape[0]
    n = 0
    for q in range(G):
        n = max(n, count[q])
    held = 0   # vehicles that stopped or will finish before the others: their state is held
    for q in range(G):
        if result[q, 0] < n:
            held += 1
    u = work[0:2]
    x = work[2:2 + NSTATES]
    w = work[2 + NSTATES:6 + NSTATES]
    out = work[6 + NSTATES:6 + NSTATES + NOUTPUTS]
    xn = work[6 + NSTATES + NOUTPUTS:6 + 2 * NSTATES + NOUTPUTS]
    stages = work[6 + 2 * NSTATES + NOUTPUTS:VECTOR_WORK].reshape(4, NSTATES)
    for i in range(i0, i1):
        ri = i - i0   # R holds the rows of steps i0 .. i1
        flagged = outputs_lanes(X, C, ua, R, ri, Y, flag)
        for q in range(G):
            how[q] = IDLE
            if i >= result[q, 0]:
                if cov[q] and not saved[q]:   # its column goes on with the loops: kept
                    to_row(ST, q, cs[lanes[q]])
                    saved[q] = 1
                continue
            j = lanes[q]
            if flagged and flag[q]:
                code = redo_outputs(X, c[j], ua, R, ri, q, x, w, out, Y)
                if code >= 0:
                    result[q, 0] = i
                    result[q, 1] = code
                    held += 1
                    if cov[q]:
                        to_row(ST, q, cs[j])
                        saved[q] = 1
                    continue
            how[q] = SCALAR
            if kind == 3 and cov[q]:
                if ST[q] != 0.0:   # initialised
                    how[q] = LANES   # stepped by the loops across vehicles, below
                    continue
                how[q] = SCALAR_FIRST
                to_row(ST, q, cs[j])
            for v in range(10):
                m[v] = Y[2 + v][q]
            if kind != 0:   # a call with four arrays: 25-80 ns a vehicle-step, measured
                controller_step(kind, cp[j], cs[j], m, dt, u)
            else:
                u[0] = 0.0
                u[1] = 0.0
            U[0, q] = u[0]
            U[1, q] = u[1]
        if kind == 3 and PT.shape[1] > 0:
            lanes_step(cp, cs, lanes, PT, ST, Y, W, U, how, dt, two, four)
        for q in range(G):
            if how[q] == IDLE:
                continue
            j = lanes[q]
            t = (k0[j] + i) * dt
            gj = g[j]
            gate_accept(gj, U[0, q], U[1, q], t, force_limit[j])
            stale, changed = gate_command(gj, t, timeout[j])
            events[q, i] = (1 if stale else 2) if changed else 0
            u1 = 0.0 if stale else gj[0]
            u2 = 0.0 if stale else gj[1]
            r = i - i0
            if full:
                rec[q, r, REC_T] = t
                for v in range(4):
                    rec[q, r, REC_ROAD + v] = R[ri, v, q]
                for v in range(NOUTPUTS):
                    rec[q, r, REC_OUTPUTS + v] = Y[v][q]
                for v in range(NSTATES):
                    rec[q, r, REC_STATE + v] = X[v][q]
            else:   # a study's rows: the columns the metrics' pass reads, and no others
                for v in _PASS_OUTPUTS:
                    rec[q, r, REC_OUTPUTS + v] = Y[v][q]
                for v in _PASS_STATES:
                    rec[q, r, REC_STATE + v] = X[v][q]
            rec[q, r, REC_FORCE] = u1
            rec[q, r, REC_FORCE + 1] = u2
            ua[0, q] = min(max(u1, -force_limit[j]), force_limit[j])
            ua[1, q] = min(max(u2, -force_limit[j]), force_limit[j])
        flagged = rk4_lanes(X, XN, C, ua, R, ri, dt, flag)
        if flagged or held:
            for q in range(G):
                if i >= result[q, 0]:
                    for v in range(NSTATES):
                        XN[v][q] = X[v][q]
                elif flag[q]:
                    redo_rk4(X, XN, c[lanes[q]], ua, R, ri, dt, q, x, w, xn, stages)
        copy_lanes(XN, X, G)


@kernel(nogil=True)
def run_block(kind, cp, cs, c, x, u_applied, g, road, lanes, k0, count, dt, timeout,
              force_limit, rec, events, result, win=None):
    """`vector_block` for the vehicles ``lanes`` (G,) of a batch kept as rows, in one call
    without the GIL: their columns made, the state `x` (N, 8) and `u_applied` (N, 2) put
    back.  Batch rows as `vector_block`'s; per called vehicle q: road rows ``road[q]`` (G, n,
    4), ``count[q]`` steps, record rows ``rec[q]`` (G, n, RECORD_WIDTH), ``events[q]`` (G, n);
    ``result[q]`` = (steps done, code).

    With `win` (`window_pass.stacked`: the called vehicles' metrics windows), ``rec[q]``
    holds the rows of ``rec.shape[1]`` steps at a time, and after each such part every
    vehicle's rows go through its `window_pass` while they are in the caches (a study's
    record of 8 x 10,000 steps, 20 MB, would have left them); the metrics are those of the
    whole block in one pass (`window_pass` does not depend on how a record is cut).

    The columns are allocated here and passed to `vector_block` as arguments of their own:
    what its ``noalias`` declaration covers (arrays made inside it would need run-time
    overlap checks), without an array unboxed from Python for each row.
    """
    G = lanes.shape[0]
    n = road.shape[1]
    X = np.empty((NSTATES, G))
    XN = np.empty((NSTATES, G))
    Y = np.zeros((NOUTPUTS, max(G, _columns(G))))   # MFAFLC's padding columns read zeros
    C = np.empty((12, G))
    ua = np.empty((2, G))
    part = n if win is None else rec.shape[1]
    R = np.empty((min(part, n), 4, G))   # the road of one part, across vehicles
    for q in range(G):
        j = lanes[q]
        for v in range(NSTATES):
            X[v, q] = x[j, v]
        for v in range(12):
            C[v, q] = c[j, v]
        ua[0, q] = u_applied[j, 0]
        ua[1, q] = u_applied[j, 1]
        result[q, 0] = count[q]
        result[q, 1] = -1
    full = 1 if win is None else 0   # a study's rows: only what `rows_pass` reads
    flag, m, work = np.empty(G, dtype=np.int64), np.empty(10), np.empty(VECTOR_WORK)
    # MFAFLC's columns (`mfaflc_lanes`): its law across the vehicles
    Gc = _columns(G) if kind == 3 else 0
    PT = np.empty((P_FIXED, Gc))
    ST = np.zeros(S_FIXED * LP)
    W = np.zeros(W_ROWS * LP)
    U = np.empty((2, G))
    how = np.zeros(G, dtype=np.int64)
    cov = np.zeros(G, dtype=np.int64)
    saved = np.zeros(G, dtype=np.int64)
    two, four = np.empty(2), np.empty(4)
    if kind == 3:
        columns_in(cp, cs, lanes, PT, ST, cov)
    for i0 in range(0, n, max(part, 1)):
        i1 = min(n, i0 + part)
        for i in range(i0, i1):   # transposed a part at a time: while in the caches
            for v in range(4):
                for q in range(G):
                    R[i - i0, v, q] = road[q, i, v]
        vector_block(kind, cp, cs, c, g, k0, timeout, force_limit, lanes, count, C, rows8(X),
                     rows8(XN), rows16(Y), ua, R, dt, rec, events, flag, m, work, result,
                     i0, i1, PT, ST, W, U, how, cov, saved, two, four, full)
        if win is not None:
            rows_pass(win, rec, result, i0, i1)
    if kind == 3:
        columns_out(cs, lanes, ST, cov, saved)
    for q in range(G):
        j = lanes[q]
        for v in range(NSTATES):
            x[j, v] = X[v, q]
        u_applied[j, 0] = ua[0, q]
        u_applied[j, 1] = ua[1, q]
