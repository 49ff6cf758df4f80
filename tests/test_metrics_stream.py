"""The streaming pieces of the metrics (metrics_stream) against the whole-array reference."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from halfcar_bringup.metrics import compute as mx
from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_bringup.metrics.stream import BandDFT, SettlingTracker, hann_dft
from halfcar_bringup.metrics.weighting import wk_filtered, wk_sos
from halfcar_plant.rundata import RunData
from halfcar_plant.model import VehicleParams

DT = 1e-3


def _blocks(n, rng, top=1500):
    i = 0
    while i < n:
        b = int(rng.integers(1, top))
        yield i, min(n, i + b)
        i += b


@pytest.mark.parametrize('n', [1000, 1999, 3000, 20_000, 60_001])
def test_band_dft_equals_fft_peak(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * DT
    x = rng.normal(size=n) + 3.0 * np.sin(2 * np.pi * 1.1 * t) + 0.2
    ref = mx.fft_peak(x, DT, *mx.FFT_BAND)
    dft = BandDFT(n, DT, mx.FFT_BAND)
    for a, b in _blocks(n, rng):
        dft.add(x[a:b])
    got = dft.peak()
    if math.isnan(ref[0]):
        assert all(math.isnan(v) for v in got)
    else:
        assert got[0] == ref[0] and got[1] == pytest.approx(ref[1], rel=1e-11)


@pytest.mark.parametrize('n', [1, 2, 3, 64, 999, 10_000, 600_000])
def test_the_closed_form_dft_of_the_hann_window_is_numpys(n):
    k = np.arange(n // 2 + 1)
    ref = np.fft.rfft(np.hanning(n))
    got = hann_dft(k, n)
    assert np.max(np.abs(got - ref)) <= 1e-14 * max(1.0, np.max(np.abs(ref)))


def test_band_dft_of_a_short_record_is_nan():
    dft = BandDFT(1000, DT, mx.FFT_BAND)
    dft.add(np.ones(999))
    assert all(math.isnan(v) for v in dft.peak())


@pytest.mark.parametrize('seed', range(4))
def test_settling_tracker_equals_settling_time(seed):
    rng = np.random.default_rng(seed)
    n = 3000
    t = np.arange(n) * DT + 0.25
    x = np.exp(-t / 0.3) * np.sin(2 * np.pi * 2 * t) * (1 + 0.3 * rng.normal(size=n))
    if seed == 3:
        x[-1] = 10.0   # still outside at the end: nan
    tr = SettlingTracker(mx.SETTLING_BAND)
    for a, b in _blocks(n, rng, 700):
        tr.add(t[a:b], x[a:b])
    ref, got = mx.settling_time(t, x, t0=0.25), tr.result(0.25)
    assert (math.isnan(ref) and math.isnan(got)) or got == ref
    assert tr.size < 200     # the stack holds the transient's suffix maxima only


@pytest.mark.parametrize('f', [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 31.5, 80.0])
def test_wk_filter_steady_state_gain_matches_the_weighting(f):
    """The IIR's steady-state gain against |Wk(f)|: 5e-5 up to 8 Hz, 3e-4 at 16 Hz, 0.3 % at
    31.5 Hz, 1.5 % at 80 Hz (the bilinear transform's shape near the 100 Hz band limit)."""
    t = np.arange(20_000) * DT
    y = wk_filtered(np.sin(2 * np.pi * f * t), DT, mx.WK_PARAMS)
    gain = mx.rms(y[10_000:]) * math.sqrt(2)
    tol = 5e-5 if f <= 8 else 3e-4 if f <= 16 else 3e-3 if f <= 40 else 1.5e-2
    assert gain == pytest.approx(abs(mx.wk_response(f)), rel=tol)


def test_wk_sections_are_stable():
    for dt in (1e-3, 1e-4, 5e-3):
        sos = wk_sos(dt, mx.WK_PARAMS)
        for b0, b1, b2, a0, a1, a2 in sos:
            assert np.all(np.abs(np.roots([1.0, a1, a2])) < 1.0)


def _block(k0, n, rng):
    t = (k0 + np.arange(n)) * DT
    z = rng.normal(size=(n, 2))
    return RunData(t=t, road=z, road_rate=z, heave_acc=rng.normal(size=n),
                   pitch_acc=rng.normal(size=n), corner_pos=z, corner_vel=z, corner_acc=z,
                   deflection=z, deflection_rate=z, tyre_deflection=z, tyre_load=z,
                   position=rng.normal(size=(n, 4)), velocity=rng.normal(size=(n, 4)), force=z)


def _peak_traced(seconds):
    rng = np.random.default_rng(0)
    n = int(seconds / DT)
    acc = MetricsAccumulator(VehicleParams(), DT, steady_state_from=seconds / 2, bump=True,
                                samples=n)
    blocks = [_block(0, 1000, rng)]
    tracemalloc.start()
    for k0 in range(0, n, 1000):
        b = blocks[0]
        acc.write_block(RunData(**{**b.__dict__, 't': b.t + k0 * DT}))
    acc.result()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def test_accumulator_memory_does_not_grow_with_the_run():
    # both longer than RECORD_FFT_SAMPLES: the spectra stream (a shorter record keeps copies)
    short, long = _peak_traced(200.0), _peak_traced(600.0)
    assert long < 1.5 * short + 200_000, (short, long)
    assert long < 4_000_000   # the 600 s signals alone would be 9.6 MB


def test_the_one_pass_gives_each_filters_own_numbers():
    """`window_pass` runs the Wk and We recursions side by side, states in registers: its
    weighted signals equal each filter's own `filter`, bit for bit, for Wk with We on strided
    record columns cut in uneven blocks, and stable random filters of one to four sections
    each; five sections are refused in one line."""
    from halfcar_bringup.metrics.compute import WE_PARAMS, WK_PARAMS
    from halfcar_bringup.metrics.weighting import WkFilter
    from halfcar_bringup.metrics.window_pass import PAIR_SECTIONS, WindowStats
    rng = np.random.default_rng(11)
    rec = rng.normal(size=(5000, 31))

    def random_filter(sections):
        f = WkFilter(1e-3, WK_PARAMS)
        poles = rng.uniform(0.1, 0.9, size=(sections, 2))
        f.sos = np.column_stack([rng.normal(size=(sections, 3)), np.ones(sections),
                                 -(poles[:, 0] + poles[:, 1]), poles[:, 0] * poles[:, 1]])
        f.zi = np.zeros((sections, 2))
        return f

    pairs = [(WkFilter(1e-3, WK_PARAMS), WkFilter(1e-3, WE_PARAMS))]
    pairs += [(random_filter(a), random_filter(b)) for a in range(1, PAIR_SECTIONS + 1)
              for b in (1, PAIR_SECTIONS)]
    for a, b in pairs:
        a2, b2 = WkFilter(1e-3, WK_PARAMS), WkFilter(1e-3, WK_PARAMS)
        a2.sos, a2.zi, b2.sos, b2.zi = a.sos, a.zi.copy(), b.sos, b.zi.copy()
        stats = WindowStats(1e-3, [1.0, 1.0], 1.0)
        for lo, hi in ((0, 1), (1, 1234), (1234, 5000)):
            block = RunData.from_record(rec[lo:hi], copy=False)   # strided columns
            got = np.empty(hi - lo), np.empty(hi - lo)
            stats.add(block, *got, (a, b))
            want = (a2.filter(block.heave_acc), b2.filter(block.pitch_acc))
            for g, w in zip(got, want):
                np.testing.assert_array_equal(g, w)
        np.testing.assert_array_equal(a.zi, a2.zi)
        np.testing.assert_array_equal(b.zi, b2.zi)
    x = np.empty(3)
    with pytest.raises(ValueError, match='at most 4 sections, got 5 and 2'):
        stats.add(RunData.from_record(rec[:3], copy=False), x, x,
                  (random_filter(5), random_filter(2)))


def test_a_batchs_fft_peaks_worked_out_together_are_each_accumulators_own():
    """`fft_peaks_of` (what `run_batch` calls before the results): the metrics of every
    accumulator equal those of its twin left to work its peaks out alone, whatever the mix:
    records of two lengths, a steady-state window, a record the band DFT streams; and
    a block written after it is taken into the next result, not the earlier peaks."""
    from halfcar_bringup.metrics.accumulator import RECORD_FFT_SAMPLES, fft_peaks_of
    rng = np.random.default_rng(5)
    made = []
    for n, ss in ((4000, None), (4000, 1.0), (3000, None), (RECORD_FFT_SAMPLES + 10, None)):
        size = 1500 if n < 10_000 else 20_000
        blocks = [_block(k0, min(size, n - k0), rng) for k0 in range(0, n, size)]
        pair = [MetricsAccumulator(VehicleParams(), DT, steady_state_from=ss, samples=n)
                for _ in range(2)]
        for acc in pair:
            for b in blocks:
                acc.write_block(b)
        made.append(pair)
    fft_peaks_of([together for together, _ in made])
    assert sum(a._all.spectra.known is not None for a, _ in made) == 3   # not the streamed one
    for together, alone in made:
        got, want = together.result(), alone.result()
        assert got.keys() == want.keys()
        assert all(got[k] == want[k] or (math.isnan(got[k]) and math.isnan(want[k]))
                   for k in want), [k for k in want if got[k] != want[k]]
    together, alone = made[0]
    extra = _block(4000, 500, rng)
    for acc in (together, alone):
        acc.write_block(extra)
    assert together._all.spectra.known is None
    key = 'heave_acc_fft_peak_mps2'
    assert together.result()[key] == alone.result()[key]


def test_the_pass_inside_the_loop_reads_only_the_columns_a_studys_rows_hold():
    """`rows_pass` reads `PASS_COLUMNS` only: what the compiled loop writes of a study's
    record rows (`loop.vector_block`, ``full`` 0). With every other column NaN its metrics
    are those of fully written rows, bit for bit; and the columns are outputs, states or
    the forces (the loop's groups)."""
    from halfcar_bringup.metrics.window_pass import PASS_COLUMNS, rows_pass, stacked, unstack
    from halfcar_plant.rundata import REC_FORCE, REC_OUTPUTS, RECORD_WIDTH
    assert all(REC_OUTPUTS <= c < REC_FORCE + 2 for c in PASS_COLUMNS)
    rng = np.random.default_rng(3)
    n, G = 400, 3
    rec = rng.normal(size=(G, n, RECORD_WIDTH))
    holed = np.full_like(rec, np.nan)
    holed[:, :, list(PASS_COLUMNS)] = rec[:, :, list(PASS_COLUMNS)]
    results = []
    for rows in (rec, holed):
        accs = [MetricsAccumulator(VehicleParams(), DT, samples=n) for _ in range(G)]
        windows = [acc.fused() for acc in accs]
        win = stacked(windows, n, n)
        rows_pass(win, rows, np.array([[n, -1]] * G, dtype=np.int64), 0, n)
        unstack(windows, win)
        for q, acc in enumerate(accs):
            acc.took(0.0, win[10][q], win[11][q])
        results.append([acc.result() for acc in accs])
    for got, want in zip(*results):
        assert all(got[k] == want[k] or (math.isnan(got[k]) and math.isnan(want[k]))
                   for k in want), [k for k in want if got[k] != want[k]]
