"""`window_pass`: every streamed statistic of a metrics window in one pass over a block.

A sweep's block is a vehicle's whole record (10,000 rows of 31 columns, 2.5 MB), which has
left the caches by the time its metrics are taken.  The statistics need columns on all of
a row's cache lines, so each pass over the block reads the whole record again: four passes
(the weighting filters, the dose statistics, the running peaks, the copies for the FFT)
cost four cold reads.  One pass costs one, and keeps every running sum in a register.

Each statistic is the same sequence of operations as in its definition (the Wk / We
filters of `metrics.weighting`, the slots of `metrics.dose.one_shot_stats`), in index
order, so the numbers do not depend on how a record is cut in blocks.
"""

from __future__ import annotations

import numpy as np

from halfcar_bringup.metrics.dose import NSTATS, window_samples
from halfcar_plant.jit import kernel
from halfcar_plant.rundata import RECORD_COLUMNS

NWINDOW = 15
"""Slots of the running statistics `wst` (see `window_pass`)."""

PAIR_SECTIONS = 4
"""Sections of each weighting filter `window_pass` runs at most (Wk has 4, We 3)."""

_COLUMN = {name: i for name, i, _ in RECORD_COLUMNS}
_HEAVE, _PITCH, _RATE = _COLUMN['heave_acc'], _COLUMN['pitch_acc'], _COLUMN['velocity'] + 1
_DEFL, _DRATE = _COLUMN['deflection'], _COLUMN['deflection_rate']
_TYRE, _FORCE = _COLUMN['tyre_load'], _COLUMN['force']
"""The record rows' columns `window_pass` reads (`rows_pass`)."""
PASS_COLUMNS = (_HEAVE, _PITCH, _RATE, _DEFL, _DEFL + 1, _DRATE, _DRATE + 1, _TYRE, _TYRE + 1,
                _FORCE, _FORCE + 1)
"""The same, one by one: all the compiled loop writes of a study's rows."""

_NO_FILTER = (np.zeros((1, 6)), np.zeros((1, 2)))
_EMPTY = np.zeros(0)


@kernel(inline=True)
def _section(sos, s, v, z0, z1):
    """One direct form II transposed section on floats: (output, new state)."""
    y = sos[s, 0] * v + z0
    return y, sos[s, 1] * v - sos[s, 4] * y + z1, sos[s, 2] * v - sos[s, 5] * y


@kernel(inline=True)
def _peak(cur, v):
    """max(cur, |v|) with a NaN kept once seen (as numpy's maximum)."""
    a = abs(v)
    return a if (a > cur or a != a) else cur


@kernel(nogil=True)
def window_pass(sa, za, sb, zb, weigh, wk, we, heave, pitch, pitch_rate, defl, drate,
                tyre, force, lift, sat_level, wst, dst, ring, pos, hcopy, pcopy):
    """One pass over a block of n samples into the window's statistics, in place.

    weigh : with True, `heave` through the Wk sections `sa` (state `za`) into `wk` and
        `pitch` through the We sections `sb` (`zb`) into `we` (each at most `PAIR_SECTIONS`
        sections, direct form II transposed); with False `wk`, `we` are read as given.
    heave, pitch, pitch_rate : (n,); defl, drate, tyre, force : (n, 2); strided views of
        a record are fine.  lift (2,): minus the static tyre loads; sat_level: |u| counted
        as saturated from here on.
    wst (NWINDOW,) = [sum heave^2, sum pitch^2, peak |heave|, |pitch|, |pitch rate|, peak
        |deflection| (2), |tyre load| (2), |force| (2), steps with |u_c| >= sat_level (2),
        steps with either, sum wk^2].
    dst (dose.NSTATS,) = [sum wk^4, peak |wk|, max running sum of wk^2, sum we^2, sum we^4,
        peak |we|, max running sum of we^2, sum defl^2 (2), sum tyre^2 (2), steps with
        tyre < lift (2), sum u^2 (2), sum |u ddot| (2), peak |u_k - u_k-1| (2), running
        sums of wk^2 and we^2 (2), previous u (2), samples seen].
    ring (2, N): the last N squares of wk and we (zero before the record), pos (1,) its
        next slot; each time it wraps its running sums are summed afresh, so rounding
        cannot drift over a long record.
    hcopy, pcopy: (n,) to receive heave and pitch (for the FFT peak), or empty.

    The running sums live in local variables (registers): an array slot that another
    array's store may alias is reloaded and stored at every sample.  The two corners and the
    two filters are written out for the same reason (as a helper returning its state
    values, the filter pair alone ran at 250 against 70 us for 10,000 samples).
    """
    na, nb = sa.shape[0], sb.shape[0]
    a00, a01, a10, a11 = za[0, 0], za[0, 1], za[1 % na, 0], za[1 % na, 1]
    a20, a21, a30, a31 = za[2 % na, 0], za[2 % na, 1], za[3 % na, 0], za[3 % na, 1]
    b00, b01, b10, b11 = zb[0, 0], zb[0, 1], zb[1 % nb, 0], zb[1 % nb, 1]
    b20, b21, b30, b31 = zb[2 % nb, 0], zb[2 % nb, 1], zb[3 % nb, 0], zb[3 % nb, 1]
    h2, q2, hpk, qpk, rpk = wst[0], wst[1], wst[2], wst[3], wst[4]
    dpk0, dpk1, tpk0, tpk1, fpk0, fpk1 = wst[5], wst[6], wst[7], wst[8], wst[9], wst[10]
    sat0, sat1, sat_any, wk2 = wst[11], wst[12], wst[13], wst[14]
    k4, kpk, kmax, e2, e4, epk, emax = dst[0], dst[1], dst[2], dst[3], dst[4], dst[5], dst[6]
    d0, d1, y0, y1, l0, l1 = dst[7], dst[8], dst[9], dst[10], dst[11], dst[12]
    u0, u1, w0, w1, j0, j1 = dst[13], dst[14], dst[15], dst[16], dst[17], dst[18]
    rk, re, up0, up1, seen = dst[19], dst[20], dst[21], dst[22], dst[23]
    lift0, lift1 = lift[0], lift[1]
    nring = ring.shape[1]
    p = pos[0]
    keep = hcopy.shape[0] > 0
    for i in range(heave.shape[0]):
        h, q = heave[i], pitch[i]
        if weigh:
            x, a00, a01 = _section(sa, 0, h, a00, a01)
            if na > 1:
                x, a10, a11 = _section(sa, 1, x, a10, a11)
            if na > 2:
                x, a20, a21 = _section(sa, 2, x, a20, a21)
            if na > 3:
                x, a30, a31 = _section(sa, 3, x, a30, a31)
            wk[i] = x
            y, b00, b01 = _section(sb, 0, q, b00, b01)
            if nb > 1:
                y, b10, b11 = _section(sb, 1, y, b10, b11)
            if nb > 2:
                y, b20, b21 = _section(sb, 2, y, b20, b21)
            if nb > 3:
                y, b30, b31 = _section(sb, 3, y, b30, b31)
            we[i] = y
        else:
            x, y = wk[i], we[i]
        # the dose: weighted heave x, weighted pitch y
        x2 = x * x
        wk2 += x2
        k4 += x2 * x2
        kpk = _peak(kpk, x)
        rk += x2 - ring[0, p]
        ring[0, p] = x2
        y2 = y * y
        e2 += y2
        e4 += y2 * y2
        epk = _peak(epk, y)
        re += y2 - ring[1, p]
        ring[1, p] = y2
        p += 1
        if p == nring:
            p = 0
            s = 0.0
            for j in range(nring):
                s += ring[0, j]
            rk = s
            s = 0.0
            for j in range(nring):
                s += ring[1, j]
            re = s
        if rk > kmax:
            kmax = rk
        if re > emax:
            emax = re
        f0, f1 = force[i, 0], force[i, 1]
        g0, g1 = defl[i, 0], defl[i, 1]
        t0, t1 = tyre[i, 0], tyre[i, 1]
        d0 += g0 * g0
        d1 += g1 * g1
        y0 += t0 * t0
        y1 += t1 * t1
        if t0 < lift0:
            l0 += 1.0
        if t1 < lift1:
            l1 += 1.0
        u0 += f0 * f0
        u1 += f1 * f1
        w0 += abs(f0 * drate[i, 0])
        w1 += abs(f1 * drate[i, 1])
        if seen > 0.0:
            du = abs(f0 - up0)
            if du > j0 or du != du:
                j0 = du
            du = abs(f1 - up1)
            if du > j1 or du != du:
                j1 = du
        up0, up1 = f0, f1
        seen += 1.0
        # the running peaks and counts of the raw signals
        h2 += h * h
        q2 += q * q
        hpk = _peak(hpk, h)
        qpk = _peak(qpk, q)
        rpk = _peak(rpk, pitch_rate[i])
        dpk0 = _peak(dpk0, g0)
        dpk1 = _peak(dpk1, g1)
        tpk0 = _peak(tpk0, t0)
        tpk1 = _peak(tpk1, t1)
        fpk0 = _peak(fpk0, f0)
        fpk1 = _peak(fpk1, f1)
        hit0 = abs(f0) >= sat_level
        hit1 = abs(f1) >= sat_level
        if hit0:
            sat0 += 1.0
        if hit1:
            sat1 += 1.0
        if hit0 or hit1:
            sat_any += 1.0
        if keep:
            hcopy[i] = h
            pcopy[i] = q
    pos[0] = p
    if weigh:
        za[0, 0], za[0, 1] = a00, a01
        zb[0, 0], zb[0, 1] = b00, b01
        if na > 1:
            za[1, 0], za[1, 1] = a10, a11
        if na > 2:
            za[2, 0], za[2, 1] = a20, a21
        if na > 3:
            za[3, 0], za[3, 1] = a30, a31
        if nb > 1:
            zb[1, 0], zb[1, 1] = b10, b11
        if nb > 2:
            zb[2, 0], zb[2, 1] = b20, b21
        if nb > 3:
            zb[3, 0], zb[3, 1] = b30, b31
    wst[0], wst[1], wst[2], wst[3], wst[4] = h2, q2, hpk, qpk, rpk
    wst[5], wst[6], wst[7], wst[8], wst[9], wst[10] = dpk0, dpk1, tpk0, tpk1, fpk0, fpk1
    wst[11], wst[12], wst[13], wst[14] = sat0, sat1, sat_any, wk2
    dst[0], dst[1], dst[2], dst[3], dst[4], dst[5], dst[6] = k4, kpk, kmax, e2, e4, epk, emax
    dst[7], dst[8], dst[9], dst[10], dst[11], dst[12] = d0, d1, y0, y1, l0, l1
    dst[13], dst[14], dst[15], dst[16], dst[17], dst[18] = u0, u1, w0, w1, j0, j1
    dst[19], dst[20], dst[21], dst[22], dst[23] = rk, re, up0, up1, seen


def _checked(filters):
    """The (Wk, We) `filters`, refused in one line beyond `PAIR_SECTIONS` sections each."""
    fa, fb = filters
    if max(len(fa.sos), len(fb.sos)) > PAIR_SECTIONS:
        raise ValueError(f'window_pass: a weighting filter has at most {PAIR_SECTIONS} '
                         f'sections, got {len(fa.sos)} and {len(fb.sos)}')
    return fa, fb


class WindowStats:
    """The state of one window's `window_pass` (bounded: a ring of 2 x TAU / dt)."""

    def __init__(self, dt: float, static_load, sat_level: float):
        self.wst = np.zeros(NWINDOW)
        self.dst = np.zeros(NSTATS)
        self.ring = np.zeros((2, window_samples(dt)))
        self.pos = np.zeros(1, np.int64)
        self.lift = -np.ascontiguousarray(static_load, dtype=float)
        self.sat_level = float(sat_level)

    def add(self, b, wk, we, filters=None, copies=None) -> None:
        """Take block `b` (a `RunData`) and its Wk-weighted heave `wk` and We-weighted pitch
        `we` (n,): with `filters` (the two `WkFilter`, at most `PAIR_SECTIONS` sections
        each) written from the block's heave and pitch, else read.  `copies`: two (n,) arrays
        that receive the heave and pitch, or None."""
        if filters is None:
            (sa, za), (sb, zb) = _NO_FILTER, _NO_FILTER
        else:
            fa, fb = _checked(filters)
            sa, za, sb, zb = fa.sos, fa.zi, fb.sos, fb.zi
        hc, pc = copies if copies is not None else (_EMPTY, _EMPTY)
        window_pass(sa, za, sb, zb, filters is not None, wk, we, b.heave_acc, b.pitch_acc,
                    b.velocity[:, 1], b.deflection, b.deflection_rate, b.tyre_load, b.force,
                    self.lift, self.sat_level, self.wst, self.dst, self.ring, self.pos, hc, pc)


@kernel(nogil=True)
def rows_pass(win, rec, result, i0, i1):
    """`window_pass` of each vehicle q of a compiled call over its record rows ``rec[q]`` of
    steps i0 <= i < min(i1, result[q, 0]) (row i - i0), inside the loop (`graph.run_block`).
    `win`: `stacked` windows, one row per vehicle, the copies at steps i0 ..."""
    sa, za, sb, zb, lift, sat, wst, dst, ring, pos, hcopy, pcopy, wk, we = win
    for q in range(rec.shape[0]):
        m = min(i1, result[q, 0]) - i0
        if m <= 0:
            continue
        b = rec[q, :m]
        window_pass(sa[q], za[q], sb[q], zb[q], True, wk[:m], we[:m], b[:, _HEAVE],
                    b[:, _PITCH], b[:, _RATE], b[:, _DEFL:_DEFL + 2], b[:, _DRATE:_DRATE + 2],
                    b[:, _TYRE:_TYRE + 2], b[:, _FORCE:_FORCE + 2], lift[q], sat[q], wst[q],
                    dst[q], ring[q], pos[q], hcopy[q, i0:i0 + m], pcopy[q, i0:i0 + m])


def stacked(windows, n: int, part: int) -> tuple:
    """The state of `windows` (one `(WindowStats, (Wk, We filters))` per vehicle of a call) as
    arrays with a row per vehicle, for `rows_pass`, with room for copies of n samples and
    `part` samples of weighted signals; `unstack` puts it back."""
    stats = [w[0] for w in windows]
    fa, fb = zip(*(_checked(w[1]) for w in windows))
    G = len(windows)
    return (np.stack([f.sos for f in fa]), np.stack([f.zi for f in fa]),
            np.stack([f.sos for f in fb]), np.stack([f.zi for f in fb]),
            np.stack([st.lift for st in stats]), np.array([st.sat_level for st in stats]),
            np.stack([st.wst for st in stats]), np.stack([st.dst for st in stats]),
            np.stack([st.ring for st in stats]), np.stack([st.pos for st in stats]),
            np.empty((G, n)), np.empty((G, n)), np.empty(part), np.empty(part))


def unstack(windows, win) -> None:
    """`stacked` state `win` back into `windows` (the filters' and statistics' own arrays)."""
    _, za, _, zb, _, _, wst, dst, ring, pos = win[:10]
    for q, (st, (fa, fb)) in enumerate(windows):
        fa.zi[...], fb.zi[...] = za[q], zb[q]
        st.wst[...], st.dst[...], st.ring[...], st.pos[...] = wst[q], dst[q], ring[q], pos[q]
