"""Metrics of one run (SPEC section 7) from whole arrays; definitions in docs/metrics.md.

numpy, and the causal ISO 2631-1 filters of `metrics.stream` for the keys that
need the weighted time signal (VDV, MTVV, crest factor, We RMS).  Keys are flat,
snake_case, with the unit in the name: ``_mps2`` m/s^2, ``_radps2`` rad/s^2,
``_degps`` deg/s, ``_s`` seconds, ``_m`` metres, ``_hz``, ``_n`` N, ``_nps``
N/s, ``_w`` W, ``_jpkm`` J/km, ``_mps175`` m/s^1.75, ``_radps175``
rad/s^1.75; ``_ratio_`` and ``_share_`` keys are dimensionless (peak or RMS /
limit or static load, fraction of steps), and so is ``_crest_factor``.
Per-corner keys end in ``_front`` / ``_rear``.
"""

from __future__ import annotations

import functools
import inspect
import math
import threading
from typing import Sequence

import numpy as np

from halfcar_bringup.metrics.dose import CORNERS as _CORNERS
from halfcar_bringup.metrics.dose import dose_keys, one_shot_stats
from halfcar_bringup.metrics.weighting import wk_filtered
from halfcar_plant.rundata import RunData

__all__ = ['compute_metrics', 'improvement', 'fft_peak', 'fft_peaks', 'wk_response', 'we_response',
           'weighting_response', 'wk_weighted', 'settling_time', 'rms', 'peak', 'WK_PARAMS',
           'WE_PARAMS', 'SETTLING_BAND', 'FFT_BAND']

WK_PARAMS = dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35,
                 q6=0.91, k=1.0)
"""Parameters of the Wk weighting, ISO 2631-1:1997 Annex A as restated by ISO 8041 [Hz].

f6 is 3.35 Hz and K is 1 (1.024 is the gain of Wb); docs/metrics.md.
"""

WE_PARAMS = dict(f1=0.4, f2=100.0, f3=1.0, f4=1.0, q4=0.63, k=1.0)
"""Parameters of the We weighting (rotational vibration), ISO 2631-1:1997 Annex A as
restated by ISO 8041 [Hz]: no upward step (f5 = f6 = infinity); docs/metrics.md."""

SETTLING_BAND = 0.02
"""Settling band, a fraction of the signal's peak (the 2 % criterion)."""

FFT_BAND = (0.5, 2.0)
"""Band [Hz] searched for the spectral peak of the body accelerations: the body
modes (heave 0.98 Hz, pitch 1.09 Hz), leaving out wheel hop near 9.5 Hz."""

SATURATION_TOL = 1e-9
"""|u| >= force_limit - SATURATION_TOL [N] counts as a saturated step."""

_INFO_KEYS = frozenset({'samples', 'duration_s', 'steady_state_from_s'})


def rms(x) -> float:
    """Return the root mean square of `x` (nan for an empty signal)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def peak(x) -> float:
    """Return max |x| (nan for an empty signal)."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else math.nan


def weighting_response(f, params: dict) -> np.ndarray:
    """Complex frequency response of an ISO 2631-1 weighting at `f` [Hz].

    ``H = K Hh Hl Ht Hs`` with ``p = j 2 pi f`` and ``w_i = 2 pi f_i``:
    band-limiting high pass ``Hh = 1 / (1 + sqrt2 w1/p + (w1/p)^2)``, low pass
    ``Hl = 1 / (1 + sqrt2 p/w2 + (p/w2)^2)``, a-v transition
    ``Ht = (1 + p/w3) / (1 + p/(Q4 w4) + (p/w4)^2)``, upward step
    ``Hs = (1 + p/(Q5 w5) + (p/w5)^2) / (1 + p/(Q6 w6) + (p/w6)^2) (w5/w6)^2``
    (``Hs = 1`` when `params` has no ``f5``: f5 = f6 = infinity, as We).

    Parameters
    ----------
    f : array_like
        Frequencies [Hz]; 0 gives 0 (the high pass).
    params : dict
        All of `WK_PARAMS` or of `WE_PARAMS`.

    Returns
    -------
    ndarray of complex, shape of `f`
    """
    c = params
    f = np.asarray(f, dtype=float)
    w = {k: 2 * np.pi * c[k] for k in ('f1', 'f2', 'f3', 'f4', 'f5', 'f6') if k in c}
    p = 2j * np.pi * f
    with np.errstate(divide='ignore', invalid='ignore'):
        hh = np.where(f > 0, 1 / (1 + np.sqrt(2) * w['f1'] / p + (w['f1'] / p) ** 2), 0)
    hl = 1 / (1 + np.sqrt(2) * p / w['f2'] + (p / w['f2']) ** 2)
    ht = (1 + p / w['f3']) / (1 + p / (c['q4'] * w['f4']) + (p / w['f4']) ** 2)
    hs = 1.0
    if 'f5' in c:
        hs = ((1 + p / (c['q5'] * w['f5']) + (p / w['f5']) ** 2)
              / (1 + p / (c['q6'] * w['f6']) + (p / w['f6']) ** 2) * (w['f5'] / w['f6']) ** 2)
    return c['k'] * hh * hl * ht * hs


def wk_response(f, params: dict | None = None) -> np.ndarray:
    """`weighting_response` of Wk (`WK_PARAMS`, with `params` overriding some)."""
    return weighting_response(f, dict(WK_PARAMS, **(params or {})))


def we_response(f) -> np.ndarray:
    """`weighting_response` of We (`WE_PARAMS`): rotational vibration."""
    return weighting_response(f, WE_PARAMS)


def wk_weighted(x, dt: float) -> np.ndarray:
    """`x` weighted by |Wk| in the frequency domain (zero phase, periodic extension).

    The rfft of `x` is multiplied by ``|Wk(f_k)|`` and transformed back; by
    Parseval the RMS of the result is the Wk-weighted RMS of `x`.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n == 0:
        return x.copy()
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(n, dt)
    return np.fft.irfft(spec * np.abs(wk_response(f)), n)


@functools.lru_cache(maxsize=8)
def _hann(n: int) -> tuple[np.ndarray, float]:
    """``np.hanning(n)`` (read-only) and its sum: the same numbers for every record of n
    samples (a batch's runs share one; 1.4 ms each for 10 s records)."""
    win = np.hanning(n)
    win.setflags(write=False)
    return win, win.sum()


def fft_peak(signal, dt: float, f_lo: float, f_hi: float) -> tuple[float, float]:
    """Frequency and amplitude of the largest spectral line in ``[f_lo, f_hi]``.

    Single-sided amplitude spectrum of the mean-removed `signal` with a Hann
    window, amplitude-corrected (a sine of amplitude A on a bin reads A).

    Parameters
    ----------
    signal : array_like, shape (n,)
    dt : float
        Sample time [s].
    f_lo, f_hi : float
        Band [Hz], inclusive.

    Returns
    -------
    (freq_hz, amplitude) : tuple of float
        nan, nan when the band holds no bin.
    """
    x = np.asarray(signal, dtype=float)
    n = x.size
    if n < 2:
        return math.nan, math.nan
    win, total = _hann(n)
    f, band = _band(n, dt, f_lo, f_hi)
    if band.size == 0:
        return math.nan, math.nan
    amp = 2 * np.abs(np.fft.rfft((x - x.mean()) * win)[band]) / total   # the band's bins only
    q = int(np.argmax(amp))
    return float(f[band[q]]), float(amp[q])


FFT_ROWS_SAMPLES = 1 << 18
"""`fft_peaks` transforms at most this many samples at once: its two buffers (2 MiB each),
kept by each thread and used again, bound its memory whatever the number of signals."""

_RFFT_OUT = 'out' in inspect.signature(np.fft.rfft).parameters   # numpy >= 2.0
_fft_scratch = threading.local()


def _fft_buffers(rows: int, n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """This thread's (rows, n) input and (rows, n // 2 + 1) output of `fft_peaks`'s
    transforms (the output None before numpy 2.0, whose rfft has no `out`): the same memory
    from call to call. New arrays of megabytes each call cost a page fault per 4 KiB on
    this VM (~1.3 us each: fft_peaks of 32 signals 111 against 65 us a signal)."""
    have = getattr(_fft_scratch, 'bufs', None)
    m = n // 2 + 1
    if have is None or have[0].size < rows * n or have[1].size < rows * m:
        have = (np.empty(rows * n), np.empty(rows * m, dtype=complex))
        _fft_scratch.bufs = have
    x = have[0][:rows * n].reshape(rows, n)
    return x, (have[1][:rows * m].reshape(rows, m) if _RFFT_OUT else None)


def fft_peaks(signals: Sequence[np.ndarray], dt: float, f_lo: float, f_hi: float
              ) -> list[tuple[float, float]]:
    """`fft_peak` of each of `signals` (1-D, all of one length), bit for bit, by transforms
    of many rows at once (a batch's runs).

    numpy makes an FFT's plan (its twiddle factors) once per call and transforms the rows
    one by one with it, so each row gets the numbers of its own call: 16 signals of 10,000
    samples in one call took 22 us a signal against 52 us in a call each (2026-12-22).
    """
    signals = [np.asarray(x, dtype=float) for x in signals]
    n = signals[0].size if signals else 0
    if any(x.shape != (n,) for x in signals):
        raise ValueError('fft_peaks: the signals must be 1-D and of one length')
    if n < 2:
        return [(math.nan, math.nan)] * len(signals)
    f, band = _band(n, dt, f_lo, f_hi)
    if band.size == 0:
        return [(math.nan, math.nan)] * len(signals)
    win, total = _hann(n)
    out = []
    step = max(1, FFT_ROWS_SAMPLES // n)
    for a in range(0, len(signals), step):
        part = signals[a:a + step]
        rows, spec = _fft_buffers(len(part), n)
        for row, x in zip(rows, part):
            np.subtract(x, x.mean(), out=row)   # as fft_peak's (x - x.mean()) * win
        rows *= win
        spec = np.fft.rfft(rows, axis=-1, out=spec) if spec is not None else np.fft.rfft(rows)
        amp = 2 * np.abs(spec[:, band]) / total
        for r, q in zip(amp, amp.argmax(axis=1).tolist()):
            out.append((float(f[band[q]]), float(r[q])))
    return out


@functools.lru_cache(maxsize=8)
def _band(n: int, dt: float, f_lo: float, f_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """``rfftfreq(n, dt)`` and the indices of its bins in ``[f_lo, f_hi]`` (read-only): the
    same for every record of n samples, as `_hann`."""
    f = np.fft.rfftfreq(n, dt)
    band = np.flatnonzero((f >= f_lo) & (f <= f_hi))
    for a in (f, band):
        a.setflags(write=False)
    return f, band


def settling_time(t, x, band: float = SETTLING_BAND, t0: float | None = None) -> float:
    """Time after `t0` at which ``|x|`` enters ``band * max|x|`` for good [s].

    The last sample outside the band (``|x| > band * peak``) marks the end of
    the transient; the settling time is the time of the next sample minus
    `t0` (default ``t[0]``). nan if `x` is still outside the band at the end of
    the record (not settled); 0 if it never leaves it.
    """
    t = np.asarray(t, dtype=float)
    x = np.abs(np.asarray(x, dtype=float))
    if x.size == 0:
        return math.nan
    t0 = float(t[0]) if t0 is None else float(t0)
    out = np.flatnonzero(x > band * x.max())
    if out.size == 0:
        return 0.0
    last = out[-1]
    if last == x.size - 1:
        return math.nan
    return float(t[last + 1] - t0)


def _dt(run: RunData) -> float:
    return float(np.median(np.diff(run.t))) if len(run.t) > 1 else 1e-3


def _window_metrics(run: RunData, vehicle, fft_band, weighted, speed, dt: float) -> dict:
    """The keys of one window; `weighted` = (Wk heave, We pitch), the causal filters'
    outputs at the window's samples."""
    m: dict = {}
    m['samples'] = len(run)
    m['duration_s'] = float(len(run) * dt)
    m['heave_acc_peak_mps2'] = peak(run.heave_acc)
    m['heave_acc_rms_mps2'] = rms(run.heave_acc)
    m['heave_acc_wk_rms_mps2'] = rms(wk_weighted(run.heave_acc, dt))
    m['pitch_acc_peak_radps2'] = peak(run.pitch_acc)
    m['pitch_acc_rms_radps2'] = rms(run.pitch_acc)
    m['pitch_rate_peak_degps'] = math.degrees(peak(run.pitch_rate))
    static = np.asarray(vehicle.static_tyre_load, dtype=float)
    limit = float(vehicle.deflection_limit)
    flim = float(vehicle.force_limit)
    for i, c in enumerate(_CORNERS):
        d = peak(run.deflection[:, i])
        m[f'deflection_peak_m_{c}'] = d
        m[f'deflection_ratio_{c}'] = d / limit
        m[f'tyre_load_ratio_{c}'] = peak(run.tyre_load[:, i]) / float(static[i])
        u = np.abs(np.asarray(run.force[:, i], dtype=float))
        m[f'force_ratio_{c}'] = peak(u) / flim if flim > 0 else math.nan  # no actuator
        m[f'force_saturated_share_{c}'] = (float(np.mean(u >= flim - SATURATION_TOL))
                                          if u.size else math.nan)
    u = np.abs(np.asarray(run.force, dtype=float))
    m['force_ratio'] = max(m['force_ratio_front'], m['force_ratio_rear'])
    m['force_saturated_share'] = (float(np.mean(np.any(u >= flim - SATURATION_TOL, axis=1)))
                                  if len(u) else math.nan)
    for name, sig, unit in (('heave_acc', run.heave_acc, 'mps2'),
                            ('pitch_acc', run.pitch_acc, 'radps2')):
        f, a = fft_peak(sig, dt, *fft_band)
        m[f'{name}_fft_peak_hz'] = f
        m[f'{name}_fft_peak_{unit}'] = a
    wk, we = weighted
    st = one_shot_stats(dt, wk, we, run.deflection, run.deflection_rate, run.tyre_load,
                        run.force, -static)
    m.update(dose_keys(st, dt, static, speed, float(np.sum(wk * wk))))
    return m


def compute_metrics(run: RunData, vehicle, steady_state_from: float | None = None,
                    bump: bool = False, fft_band: tuple[float, float] = FFT_BAND,
                    speed: float | None = None, dt: float | None = None) -> dict:
    """Compute the SPEC section 7 metrics of `run`.

    Parameters
    ----------
    run : RunData
        One unbatched run.
    vehicle : VehicleParams
        Limits and static loads (``deflection_limit``, ``force_limit``,
        ``static_tyre_load``).
    steady_state_from : float, optional
        Also report the window ``t >= steady_state_from`` [s] under keys
        prefixed ``ss_`` (the sine road: 5 s).
    bump : bool
        Also report settling times (``heave_settling_time_s``,
        ``pitch_settling_time_s``, ``settling_time_s`` = the later of the two),
        measured from the first sample where the road leaves zero.
    fft_band : (float, float)
        Band [Hz] of the spectral peaks.
    speed : float, optional
        Road speed V [m/s], for the energy per km (nan without it).
    dt : float, optional
        Sample time [s]; default the median spacing of ``run.t`` (whose rounding,
        about 1e-13 relative at 1 kHz, then reaches every key that uses dt).

    Returns
    -------
    dict of str to float or int
    """
    given = dt
    dt = _dt(run) if given is None else float(given)
    weighted = (wk_filtered(run.heave_acc, dt, WK_PARAMS),
                wk_filtered(run.pitch_acc, dt, WE_PARAMS))
    m = _window_metrics(run, vehicle, fft_band, weighted, speed, dt)
    if bump:
        moved = np.flatnonzero(np.any(np.abs(run.road) > 1e-12, axis=1))
        t0 = float(run.t[moved[0]]) if moved.size else float(run.t[0]) if len(run) else 0.0
        after = run.slice(start=t0)
        ts_h = settling_time(after.t, after.heave_acc, t0=t0)
        ts_p = settling_time(after.t, after.pitch_acc, t0=t0)
        m['heave_settling_time_s'] = ts_h
        m['pitch_settling_time_s'] = ts_p
        m['settling_time_s'] = (math.nan if math.isnan(ts_h) or math.isnan(ts_p)
                                else max(ts_h, ts_p))
    if steady_state_from is not None:
        keep = run.t >= steady_state_from - 1e-9   # as RunData.slice
        window = run.slice(start=steady_state_from)
        ss = _window_metrics(window, vehicle, fft_band, tuple(w[keep] for w in weighted),
                             speed, _dt(window) if given is None else dt)
        m['steady_state_from_s'] = float(steady_state_from)
        m.update({f'ss_{k}': v for k, v in ss.items()})
    return m


def _lower_is_better(key: str) -> bool:
    base = key[3:] if key.startswith('ss_') else key
    return (base not in _INFO_KEYS and not base.endswith('_hz')
            and not base.endswith('_crest_factor'))   # a shape of the signal, not a cost


def improvement(metrics: dict, passive_metrics: dict) -> dict:
    """Reduction against the passive car [%], for every key where lower is better.

    ``100 (passive - value) / passive``: positive means better than passive,
    negative worse. Keys that are not better when lower (frequencies, sample
    counts, durations) and keys whose passive value is 0 or not finite are left
    out, and so are crest factors (they qualify the RMS method, ISO 2631-1 6.2.1).
    Keys are those of `metrics`, suffixed ``_improvement_pct``.
    """
    out = {}
    for k, v in metrics.items():
        if not _lower_is_better(k) or k not in passive_metrics:
            continue
        p = passive_metrics[k]
        if not isinstance(v, (int, float)) or not isinstance(p, (int, float)):
            continue
        if not (math.isfinite(p) and math.isfinite(v)) or p == 0:
            continue
        out[f'{k}_improvement_pct'] = 100.0 * (p - v) / p
    return out
