"""ISO 2631-1 dose metrics, road holding and actuator effort: one-shot and streaming.

The keys of docs/metrics.md ("ISO 2631-1 dose, road holding, effort"), from the
Wk-weighted heave and We-weighted pitch accelerations (the causal filters of
`metrics.stream`) and the corner signals of a window:

* `vdv`, `mtvv`, `crest_factor`: the definitions on one signal, numpy
  (ISO 2631-1:1997 6.3.2, 6.3.1, 6.2.1);
* `one_shot_stats`: the sufficient statistics of a window from whole arrays,
  numpy (the reference, `compute_metrics`);
* streamed, the same statistics are slots of `window_pass.window_pass` (one compiled
  pass per block, the 1 s running RMS kept in a ring of squares);
* `dose_keys`: the one table of the keys, formed from those statistics (both
  callers format through it, so the two key lists cannot drift apart).
"""

from __future__ import annotations

import math

import numpy as np


TAU = 1.0
"""Integration time of the running RMS for the MTVV [s] (ISO 2631-1 6.3.1: 1 s)."""

CORNERS = ('front', 'rear')
"""The per-corner key suffixes, in the order of the pair columns."""

NSTATS = 25
"""Slots of the statistics vector (see `window_pass.window_pass`, its `dst`)."""


def window_samples(dt: float) -> int:
    """Samples in the running-RMS window: ``round(TAU / dt)`` (1000 at 1 kHz)."""
    return max(int(round(TAU / dt)), 1)


def _max_window_sum(x: np.ndarray, n: int) -> float:
    """Largest sum of x^2 over n consecutive samples, zeros before the record."""
    c = np.cumsum(x * x)
    w = c.copy()
    w[n:] -= c[:-n]
    return float(np.max(w))


def vdv(x, dt: float) -> float:
    """Fourth-power vibration dose value ``(sum x^4 dt)^(1/4)`` [unit s^(1/4)] (6.3.2)."""
    x = np.asarray(x, dtype=float)
    return float(np.sum(x ** 4) * dt) ** 0.25 if x.size else math.nan


def mtvv(x, dt: float) -> float:
    """Maximum transient vibration value: the largest 1 s running RMS (6.3.1).

    The running RMS at sample k is ``sqrt(dt / TAU * sum of x_j^2 over the last
    round(TAU / dt) samples up to k)``, the signal taken as zero before the
    record (so the first second is a partial sum over TAU, never above the
    first full window's value; a record shorter than TAU gives
    ``sqrt(sum x^2 dt / TAU)``).
    """
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return math.nan
    return math.sqrt(max(_max_window_sum(x, window_samples(dt)), 0.0) * dt / TAU)


def crest_factor(x) -> float:
    """Peak of |x| over its RMS (6.2.1); nan for an empty or all-zero signal."""
    x = np.asarray(x, dtype=float)
    r = math.sqrt(float(np.mean(x * x))) if x.size else 0.0
    return float(np.max(np.abs(x))) / r if r > 0 else math.nan


def one_shot_stats(dt: float, wk, we, defl, drate, tyre, force, lift) -> np.ndarray:
    """The dose statistics of `window_pass` from whole arrays, by numpy (the reference).

    `wk`, `we` (n,); `defl`, `drate`, `tyre`, `force` (n, 2); `lift` (2,) is
    minus the static loads.  The streaming-only slots (running sums, previous
    u) stay 0.
    """
    st = np.zeros(NSTATS)
    n = len(wk)
    st[23] = n
    if n == 0:
        return st
    wk, we = np.asarray(wk, float), np.asarray(we, float)
    window = window_samples(dt)
    st[0:3] = np.sum(wk ** 4), np.max(np.abs(wk)), _max_window_sum(wk, window)
    st[3:7] = (np.sum(we * we), np.sum(we ** 4), np.max(np.abs(we)),
               _max_window_sum(we, window))
    st[7:9] = np.sum(defl * defl, axis=0)
    st[9:11] = np.sum(tyre * tyre, axis=0)
    st[11:13] = np.sum(tyre < lift, axis=0)
    st[13:15] = np.sum(force * force, axis=0)
    st[15:17] = np.sum(np.abs(force * drate), axis=0)
    st[17:19] = np.max(np.abs(np.diff(force, axis=0)), axis=0) if n > 1 else 0.0
    return st


def dose_keys(st, dt: float, static_load, speed: float | None, wk_sumsq: float) -> dict:
    """The keys of docs/metrics.md from the statistics `st` of one window.

    `static_load` (2,) [N]; `speed` V [m/s] (None: energy per km is nan);
    `wk_sumsq` the sum of the weighted heave's squares (its RMS is the crest
    factor's denominator).
    """
    n = int(st[23])
    nan = math.nan

    def root(v, p=0.5):
        return float(v) ** p if n else nan

    def crest(peak, sumsq):
        return float(peak) / math.sqrt(sumsq / n) if n and sumsq > 0 else nan

    m = {'heave_acc_wk_vdv_mps175': root(st[0] * dt, 0.25),
         'heave_acc_wk_mtvv_mps2': root(st[2] * dt / TAU),
         'heave_acc_wk_crest_factor': crest(st[1], wk_sumsq),
         'pitch_acc_we_rms_radps2': root(st[3] / max(n, 1)),
         'pitch_acc_we_vdv_radps175': root(st[4] * dt, 0.25),
         'pitch_acc_we_mtvv_radps2': root(st[6] * dt / TAU),
         'pitch_acc_we_crest_factor': crest(st[5], st[3])}
    static = np.asarray(static_load, dtype=float)
    for c, name in enumerate(CORNERS):
        m[f'deflection_rms_m_{name}'] = root(st[7 + c] / max(n, 1))
        m[f'tyre_load_rms_ratio_{name}'] = root(st[9 + c] / max(n, 1)) / float(static[c])
        m[f'tyre_liftoff_share_{name}'] = float(st[11 + c]) / n if n else nan
        m[f'force_rms_n_{name}'] = root(st[13 + c] / max(n, 1))
        m[f'power_mean_w_{name}'] = float(st[15 + c]) / n if n else nan
        m[f'force_rate_peak_nps_{name}'] = float(st[17 + c]) / dt if n > 1 else nan
    power = m['power_mean_w_front'] + m['power_mean_w_rear']
    m['power_mean_w'] = power
    # E = sum |P| dt = P n dt over a distance V n dt: P / V [J/m], times 1000 m/km
    m['energy_per_km_jpkm'] = 1000.0 * power / speed if speed else nan
    return m
