"""`MetricsAccumulator`: the metrics of SPEC section 7 from the run itself, block by block.

A sink of the embedded graph (``write_block``) with the keys of
`metrics.compute_metrics`; the streaming pieces are in `metrics.stream`, the
choices in docs/metrics.md ("Metrics from the run").
"""

from __future__ import annotations

import math

import numpy as np

from halfcar_bringup.metrics.compute import (_CORNERS, FFT_BAND, SATURATION_TOL, SETTLING_BAND,
                                             WE_PARAMS, WK_PARAMS, fft_peak, fft_peaks)
from halfcar_bringup.metrics.dose import dose_keys
from halfcar_bringup.metrics.stream import BandDFT, SettlingTracker
from halfcar_bringup.metrics.weighting import WkFilter
from halfcar_bringup.metrics.window_pass import WindowStats
from halfcar_plant.rundata import RunData


class _Growing:
    """A float64 array grown by doubling: the fallback copy of a signal for its FFT peak."""

    def __init__(self, capacity: int = 4096):
        self.data = np.empty(capacity)
        self.n = 0

    def grow(self, count: int) -> np.ndarray:
        """The next `count` slots, for the caller to fill."""
        need = self.n + count
        if need > self.data.size:
            grown = np.empty(max(2 * self.data.size, need))
            grown[:self.n] = self.data[:self.n]
            self.data = grown
        self.n = need
        return self.data[need - count:need]

    def view(self) -> np.ndarray:
        return self.data[:self.n]


RECORD_FFT_SAMPLES = 1 << 17
"""Records up to this long (131 s at 1 kHz, 2 MiB for both signals) are kept and transformed
once at the end with `metrics.fft_peak` (the reference itself, a tenth of the band DFT's cost
on a 10 s run); longer ones stream through `BandDFT` (memory flat, docs/metrics.md)."""


class _Spectra:
    """FFT peaks of heave and pitch acceleration: copies of both signals for a record of
    unknown length or up to `RECORD_FFT_SAMPLES`, else a band DFT."""

    def __init__(self, samples: int | None, dt: float, band):
        self.dt, self.band = dt, band
        stream = samples is not None and samples > RECORD_FFT_SAMPLES
        self.dft = BandDFT(samples, dt, band, count=2) if stream else None
        size = samples or 4096
        self.copies = None if stream else (_Growing(size), _Growing(size))
        self.known: tuple | None = None
        """both peaks of the copies as they are, when `fft_peaks_of` worked them out"""

    def slots(self, count: int):
        """Where the next `count` samples of heave and pitch are copied: views of the
        copies, or None when the band DFT streams."""
        if self.dft is not None:
            return None
        self.known = None
        return self.copies[0].grow(count), self.copies[1].grow(count)

    def stream(self, heave, pitch) -> None:
        """The band DFT's share of a block (nothing when the record is copied)."""
        if self.dft is not None:
            self.dft.add(heave, pitch)

    def peak(self, i: int) -> tuple[float, float]:
        if self.dft is not None:
            return self.dft.peak(i)
        if self.known is not None:
            return self.known[i]
        return fft_peak(self.copies[i].view(), self.dt, *self.band)


def fft_peaks_of(accumulators) -> None:
    """The FFT peaks of every copied record of `accumulators` (a batch's), worked out
    together: one transform per record length (`metrics.fft_peaks`, the same numbers as
    each alone) instead of two per run; `result` then reads them."""
    groups: dict[tuple, list[_Spectra]] = {}
    for acc in accumulators:
        for window in (acc._all, acc._ss):
            sp = None if window is None else window.spectra
            if sp is not None and sp.copies is not None and sp.known is None:
                groups.setdefault((sp.copies[0].n, sp.dt, sp.band), []).append(sp)
    for (_, dt, band), spectra in groups.items():
        peaks = fft_peaks([c.view() for sp in spectra for c in sp.copies], dt, *band)
        for j, sp in enumerate(spectra):
            sp.known = (peaks[2 * j], peaks[2 * j + 1])


class _Window:
    """Streaming metrics of one window (the run, or its steady state)."""

    def __init__(self, vehicle, dt: float, fft_band, samples: int | None, static_load):
        self.flim = float(vehicle.force_limit)
        self.dt = dt
        self.n = 0
        self.spectra = _Spectra(samples, dt, fft_band)
        self.static = static_load
        self.stats = WindowStats(dt, static_load, self.flim - SATURATION_TOL)

    def add(self, b: RunData, wk, we, filters=None) -> None:
        """Take block `b` and the Wk-weighted heave `wk` and We-weighted pitch acceleration
        `we` of its rows: with `filters` (Wk, We) written in the same pass, else given."""
        if len(b) == 0:
            return
        self.n += len(b)
        self.stats.add(b, wk, we, filters, self.spectra.slots(len(b)))
        self.spectra.stream(b.heave_acc, b.pitch_acc)

    def took(self, heave, pitch) -> None:
        """Count the samples whose statistics the loop took into `stats` itself, and keep
        their `heave` and `pitch` for the FFT peaks (the record is copied: no band DFT)."""
        self.n += len(heave)
        h, p = self.spectra.slots(len(heave))
        h[...], p[...] = heave, pitch

    def metrics(self, vehicle, speed: float | None) -> dict:
        n, nan = self.n, math.nan
        st = self.stats.wst
        wk_sumsq = float(st[14])
        pk = [float(v) if n else nan for v in st[2:5]]
        m: dict = {'samples': n, 'duration_s': float(n * self.dt),
                   'heave_acc_peak_mps2': pk[0],
                   'heave_acc_rms_mps2': math.sqrt(st[0] / n) if n else nan,
                   'heave_acc_wk_rms_mps2': math.sqrt(wk_sumsq / n) if n else nan,
                   'pitch_acc_peak_radps2': pk[1],
                   'pitch_acc_rms_radps2': math.sqrt(st[1] / n) if n else nan,
                   'pitch_rate_peak_degps': math.degrees(pk[2])}
        static = np.asarray(self.static, dtype=float)
        limit = float(vehicle.deflection_limit)
        for i, c in enumerate(_CORNERS):
            d = float(st[5 + i]) if n else nan
            m[f'deflection_peak_m_{c}'] = d
            m[f'deflection_ratio_{c}'] = d / limit
            m[f'tyre_load_ratio_{c}'] = (float(st[7 + i]) if n else nan) / float(static[i])
            m[f'force_ratio_{c}'] = (float(st[9 + i]) / self.flim
                                     if n and self.flim > 0 else nan)   # no actuator
            m[f'force_saturated_share_{c}'] = float(st[11 + i]) / n if n else nan
        m['force_ratio'] = max(m['force_ratio_front'], m['force_ratio_rear'])
        m['force_saturated_share'] = float(st[13]) / n if n else nan
        for i, (name, unit) in enumerate((('heave_acc', 'mps2'), ('pitch_acc', 'radps2'))):
            f, a = self.spectra.peak(i)
            m[f'{name}_fft_peak_hz'] = f
            m[f'{name}_fft_peak_{unit}'] = a
        m.update(dose_keys(self.stats.dst, self.dt, self.static, speed, wk_sumsq))
        return m


class MetricsAccumulator:
    """The SPEC section 7 metrics from the run itself, block by block (a graph sink).

    Memory does not grow with the run when its length is known (`samples`):
    peaks, RMS and saturation counts stream; the Wk and We weightings are causal
    IIR filters (`weighting.WkFilter`); these and the VDV, MTVV and effort sums
    are one pass over each block (`window_pass`); the 0.5-2 Hz FFT peak is the
    Hann DFT of the whole record at the band's bins only, accumulated with a
    chirp-z transform (`stream.BandDFT`); settling times keep the suffix maxima
    above the band (`stream.SettlingTracker`).  Without `samples`
    (a bag of unknown length) the two body accelerations are kept for the FFT
    peak (16 bytes per step).  Keys are those of `compute_metrics`; every value
    equals it to rounding except ``*_wk_rms_mps2``, the causal filter's RMS
    where `compute_metrics` weights the periodic record's spectrum (the
    difference, a start transient and the filter's shape above 30 Hz, is
    stated and tested in docs/metrics.md and tests/test_metrics_stream.py).  A run that
    stops before `samples` reports nan FFT peaks.

    Parameters
    ----------
    vehicle : VehicleParams
    dt : float
        Sample time [s].
    steady_state_from : float, optional
        As in `compute_metrics`.
    bump : bool
        As in `compute_metrics` (settling times).
    samples : int, optional
        Number of samples the run will have.
    speed : float, optional
        Road speed V [m/s] (`RunSpec.speed`), for the energy per km (nan without it).
    """

    keeps_blocks = False
    """no view of a block is kept (`graph.keeps_no_blocks`)"""

    def __init__(self, vehicle, dt: float, steady_state_from: float | None = None,
                 bump: bool = False, fft_band: tuple[float, float] = FFT_BAND,
                 samples: int | None = None, speed: float | None = None):
        self.vehicle = vehicle
        self.dt = float(dt)
        self.steady_state_from = steady_state_from
        self.bump = bool(bump)
        self.fft_band = fft_band
        self.samples = None if samples is None else int(samples)
        self._static = vehicle.static_tyre_load   # computed once (a property of the vehicle)
        self._all = _Window(vehicle, self.dt, fft_band, self.samples, self._static)
        self.speed = None if speed is None else float(speed)
        self._wk = WkFilter(self.dt, WK_PARAMS)
        self._we = WkFilter(self.dt, WE_PARAMS)
        self._ss = None
        self._before_ss = 0
        self._t0 = None       # first time the road leaves zero (bump)
        self._first_t = None
        if self.bump:
            self._settle_all = (SettlingTracker(SETTLING_BAND), SettlingTracker(SETTLING_BAND))
            self._settle_moved = (SettlingTracker(SETTLING_BAND), SettlingTracker(SETTLING_BAND))

    def write_block(self, block: RunData) -> None:
        """Take the next consecutive block of the run."""
        if len(block) == 0:
            return
        if self._first_t is None:
            self._first_t = float(block.t[0])
        wk, we = np.empty(len(block)), np.empty(len(block))
        self._all.add(block, wk, we, (self._wk, self._we))   # weighed in the same pass
        if self.steady_state_from is not None:
            keep = block.t >= self.steady_state_from - 1e-9   # as RunData.slice
            ss = block.slice(start=self.steady_state_from)
            if self._ss is None:
                self._before_ss += len(block) - len(ss)
                if len(ss):
                    left = None if self.samples is None else self.samples - self._before_ss
                    self._ss = _Window(self.vehicle, self.dt, self.fft_band, left,
                                       self._static)
            if self._ss is not None:
                self._ss.add(ss, wk[keep], we[keep])
        if self.bump:
            self._settle(block)

    def _settle(self, block: RunData) -> None:
        for tracker, x in zip(self._settle_all, (block.heave_acc, block.pitch_acc)):
            tracker.add(block.t, x)
        if self._t0 is None:
            moved = np.flatnonzero(np.any(np.abs(block.road) > 1e-12, axis=1))
            if not moved.size:
                return
            self._t0 = float(block.t[moved[0]])
        keep = block.t >= self._t0 - 1e-9   # as RunData.slice
        for tracker, x in zip(self._settle_moved, (block.heave_acc, block.pitch_acc)):
            tracker.add(block.t[keep], x[keep])

    def fused(self):
        """``(WindowStats, (Wk, We))`` of the run's window when the compiled loop may take
        each block's statistics itself (`window_pass.rows_pass`) while its rows are in the
        caches: no steady-state window, no settling, the record's copies kept for the FFT
        peaks; else None (this accumulator then needs its blocks)."""
        if self.steady_state_from is not None or self.bump or self._all.spectra.dft is not None:
            return None
        return self._all.stats, (self._wk, self._we)

    def took(self, t0: float, heave, pitch) -> None:
        """The loop took the statistics of ``len(heave)`` samples from `t0` (`fused`):
        count them, and keep the copies of `heave` and `pitch` for the FFT peaks."""
        if len(heave) == 0:
            return
        if self._first_t is None:
            self._first_t = float(t0)
        self._all.took(heave, pitch)

    @property
    def complete(self) -> bool:
        """False when `samples` was given and a different number of samples came."""
        return self.samples is None or self._all.n == self.samples

    def result(self) -> dict:
        """The metrics of everything written so far (keys of `compute_metrics`)."""
        m = self._all.metrics(self.vehicle, self.speed)
        if self.bump:
            if self._t0 is not None:
                t0, trackers = self._t0, self._settle_moved
            else:
                t0, trackers = (self._first_t or 0.0), self._settle_all
            ts_h, ts_p = (tr.result(t0) for tr in trackers)
            m['heave_settling_time_s'] = ts_h
            m['pitch_settling_time_s'] = ts_p
            m['settling_time_s'] = (math.nan if math.isnan(ts_h) or math.isnan(ts_p)
                                    else max(ts_h, ts_p))
        if self.steady_state_from is not None:
            ss = (self._ss or _Window(self.vehicle, self.dt, self.fft_band, None,
                                      self._static))
            m['steady_state_from_s'] = float(self.steady_state_from)
            m.update({f'ss_{k}': v for k, v in ss.metrics(self.vehicle, self.speed).items()})
        return m
