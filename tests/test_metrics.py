"""Metrics of SPEC section 7 (halfcar_bringup.metrics.compute) against known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from halfcar_bringup.metrics import compute as mx
from halfcar_plant.rundata import RunData
from halfcar_plant.model import VehicleParams

DT = 1e-3


def _run(n=10_000, **signals) -> RunData:
    """A RunData of n samples at 1 kHz, zero except for the given signals."""
    t = np.arange(n) * DT
    shapes = {'road': 2, 'road_rate': 2, 'corner_pos': 2, 'corner_vel': 2, 'corner_acc': 2,
              'deflection': 2, 'deflection_rate': 2, 'tyre_deflection': 2, 'tyre_load': 2,
              'position': 4, 'velocity': 4, 'force': 2}
    data = {k: np.zeros((n, m)) for k, m in shapes.items()}
    data['heave_acc'] = np.zeros(n)
    data['pitch_acc'] = np.zeros(n)
    for k, fn in signals.items():
        data[k] = np.broadcast_to(np.asarray(fn(t), dtype=float).T, data[k].shape[::-1]).T.copy()
    return RunData(t=t, **data)


def test_rms_and_peak_of_sine():
    t = np.arange(10_000) * DT
    x = 0.8 * np.sin(2 * np.pi * 1.0 * t)  # ten whole periods
    assert mx.rms(x) == pytest.approx(0.8 / math.sqrt(2), rel=1e-9)
    assert mx.peak(x) == pytest.approx(0.8, rel=1e-6)
    assert mx.peak(-x - 0.1) == pytest.approx(0.9, rel=1e-6)


# ISO 2631-1:1997 Table 3, Wk weighting factors x 1000 at the nominal one-third-octave
# centre frequencies 0.1-80 Hz
ISO_WK_TABLE = {0.1: 31.2, 0.125: 48.6, 0.16: 79.0, 0.2: 121, 0.25: 182, 0.315: 263,
                0.4: 352, 0.5: 418, 0.63: 459, 0.8: 477, 1.0: 482, 1.25: 484, 1.6: 494,
                2.0: 531, 2.5: 631, 3.15: 804, 4.0: 967, 5.0: 1039, 6.3: 1054, 8.0: 1036,
                10.0: 988, 12.5: 902, 16.0: 768, 20.0: 636, 25.0: 513, 31.5: 405, 40.0: 314,
                50.0: 246, 63.0: 186, 80.0: 132}


@pytest.mark.parametrize('f, factor', sorted(ISO_WK_TABLE.items()))
def test_wk_magnitude_matches_iso_table(f, factor):
    """Within 1 % and within 0.1 dB (1.2 %) at every tabulated frequency (measured: 0.024 dB
    at most, at 80 Hz)."""
    gain = abs(mx.wk_response(f))
    assert gain == pytest.approx(factor / 1000, rel=0.01)
    assert abs(20 * math.log10(gain / (factor / 1000))) < 0.1


def test_wk_weighted_rms_of_sines():
    t = np.arange(20_000) * DT
    for f in (1.0, 4.0, 8.0, 16.0):
        x = 1.5 * np.sin(2 * np.pi * f * t)
        expected = 1.5 / math.sqrt(2) * abs(mx.wk_response(f))
        assert mx.rms(mx.wk_weighted(x, DT)) == pytest.approx(expected, rel=1e-6)
    # a constant is removed (high pass), a sum of two lines adds in power
    x = 0.3 + np.sin(2 * np.pi * 1 * t) + 0.5 * np.sin(2 * np.pi * 8 * t)
    expected = math.sqrt((0.482**2 + (0.5 * 1.036) ** 2) / 2)
    assert mx.rms(mx.wk_weighted(x, DT)) == pytest.approx(expected, rel=0.01)


def test_settling_time_of_exponential_decay():
    t = np.arange(5000) * DT
    tau = 0.3
    x = np.exp(-t / tau)
    assert mx.settling_time(t, x) == pytest.approx(tau * math.log(50), abs=2 * DT)
    assert mx.settling_time(t, -x, band=0.05) == pytest.approx(tau * math.log(20), abs=2 * DT)
    growing = np.exp(t)
    assert math.isnan(mx.settling_time(t, growing))  # never settles within the record


def test_bump_settling_is_measured_from_road_onset():
    t0, tau = 0.5, 0.2

    def decay(t):
        return np.where(t >= t0, np.exp(-(t - t0) / tau) * np.cos(2 * np.pi * 1.0 * (t - t0)), 0)

    run = _run(n=4000, road=lambda t: np.where(t >= t0, 0.05, 0.0), heave_acc=decay,
               pitch_acc=lambda t: 0.5 * decay(t))
    m = mx.compute_metrics(run, VehicleParams(), bump=True)
    # |x| > 0.02 ends where the envelope exp(-s / tau) crosses 0.02, at a peak of the cosine
    assert m['heave_settling_time_s'] == pytest.approx(tau * math.log(50), abs=0.26)
    assert m['heave_settling_time_s'] <= tau * math.log(50) + 2 * DT
    assert m['settling_time_s'] == pytest.approx(m['heave_settling_time_s'])
    assert 'settling_time_s' not in mx.compute_metrics(run, VehicleParams())


def test_fft_peak_finds_line():
    t = np.arange(20_000) * DT  # 0.05 Hz bins
    rng = np.random.default_rng(0)
    x = 0.7 * np.sin(2 * np.pi * 1.1 * t) + 0.2 * np.sin(2 * np.pi * 9.5 * t) \
        + 0.01 * rng.normal(size=t.size)
    f, a = mx.fft_peak(x, DT, 0.5, 20.0)
    assert f == pytest.approx(1.1, abs=0.05 / 2)
    assert a == pytest.approx(0.7, rel=0.02)
    f2, a2 = mx.fft_peak(x, DT, 5.0, 20.0)
    assert (f2, a2) == (pytest.approx(9.5, abs=0.025), pytest.approx(0.2, rel=0.02))
    assert all(math.isnan(v) for v in mx.fft_peak(x, DT, 600.0, 700.0))


@pytest.mark.parametrize('n', [10_000, 4_097, 2_500])
@pytest.mark.parametrize('rfft_out', [True, False])
def test_fft_peaks_of_many_signals_are_each_ones_fft_peak_bit_for_bit(monkeypatch, n, rfft_out):
    """`fft_peaks`: one transform of many rows (in parts of at most FFT_ROWS_SAMPLES, here
    several) gives each signal the frequency and amplitude its own `fft_peak` gives, to the
    bit; with numpy's `out` and without it (numpy < 2.0)."""
    if rfft_out and not mx._RFFT_OUT:
        pytest.skip('numpy < 2.0: rfft has no out')
    monkeypatch.setattr(mx, '_RFFT_OUT', rfft_out)
    monkeypatch.setattr(mx, 'FFT_ROWS_SAMPLES', 3 * n + 1)   # parts of 3, 3, ... rows
    rng = np.random.default_rng(n)
    t = np.arange(n) * DT
    sigs = [rng.normal(size=n) * rng.uniform(0.1, 10.0) + np.sin(2 * np.pi * f * t)
            for f in rng.uniform(0.4, 2.2, size=11)]
    want = [mx.fft_peak(x, DT, *mx.FFT_BAND) for x in sigs]
    assert mx.fft_peaks(sigs, DT, *mx.FFT_BAND) == want
    assert mx.fft_peaks(sigs[:1], DT, *mx.FFT_BAND) == want[:1]
    assert mx.fft_peaks([], DT, *mx.FFT_BAND) == []
    assert all(math.isnan(v) for p in mx.fft_peaks(sigs, DT, 600.0, 700.0) for v in p)
    with pytest.raises(ValueError, match='of one length'):
        mx.fft_peaks([sigs[0], sigs[1][:-1]], DT, *mx.FFT_BAND)


def test_compute_metrics_against_known_answers():
    v = VehicleParams()
    static = 9.8 * (1.5 * 500 / 3.0 + 30)  # front and rear alike for a = b
    n = 10_000

    def force(t):
        front = np.where(np.arange(t.size) % 4 == 0, 2500.0, 100.0)  # 25 % at the limit
        return np.column_stack([front, np.full(t.size, -1250.0)])

    run = _run(n=n, heave_acc=lambda t: 2.0 * np.sin(2 * np.pi * t),
               pitch_acc=lambda t: 0.3 * np.sin(2 * np.pi * 2 * t),
               velocity=lambda t: np.column_stack([0 * t, 0.05 * np.cos(2 * np.pi * t),
                                                   0 * t, 0 * t]),
               deflection=lambda t: np.column_stack([0.03 * np.exp(-t), -0.05 + 0 * t]),
               tyre_load=lambda t: np.column_stack([0 * t - 0.5 * static, 0.25 * static + 0 * t]),
               force=force)
    m = mx.compute_metrics(run, v, steady_state_from=5.0)
    assert m['heave_acc_peak_mps2'] == pytest.approx(2.0, rel=1e-6)
    assert m['heave_acc_rms_mps2'] == pytest.approx(2.0 / math.sqrt(2), rel=1e-9)
    assert m['heave_acc_wk_rms_mps2'] == pytest.approx(2.0 / math.sqrt(2) * 0.482, rel=0.01)
    assert m['pitch_acc_rms_radps2'] == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)
    assert m['pitch_rate_peak_degps'] == pytest.approx(math.degrees(0.05), rel=1e-9)
    assert m['deflection_ratio_front'] == pytest.approx(0.3)
    assert m['deflection_peak_m_front'] == pytest.approx(0.03)
    assert m['deflection_ratio_rear'] == pytest.approx(0.5)
    assert m['tyre_load_ratio_front'] == pytest.approx(0.5)
    assert m['tyre_load_ratio_rear'] == pytest.approx(0.25)
    assert m['force_ratio_front'] == pytest.approx(1.0)
    assert m['force_ratio_rear'] == pytest.approx(0.5)
    assert m['force_saturated_share_front'] == pytest.approx(0.25)
    assert m['force_saturated_share_rear'] == 0.0
    assert m['force_ratio'] == pytest.approx(1.0)
    assert m['force_saturated_share'] == pytest.approx(0.25)
    assert m['heave_acc_fft_peak_hz'] == pytest.approx(1.0, abs=0.05)
    assert m['pitch_acc_fft_peak_hz'] == pytest.approx(2.0, abs=0.05)
    # steady state: t >= 5 s only
    assert m['ss_samples'] == n // 2
    assert m['ss_heave_acc_rms_mps2'] == pytest.approx(2.0 / math.sqrt(2), rel=1e-9)
    assert m['ss_deflection_ratio_front'] == pytest.approx(0.3 * math.exp(-5.0), rel=1e-9)
    assert not any(k.startswith('ss_') for k in mx.compute_metrics(run, v))


def test_static_tyre_load_used_per_corner():
    v = VehicleParams(a=1.0, b=2.0)  # front carries 2/3 of the body
    static = v.static_tyre_load
    run = _run(n=100, tyre_load=lambda t: np.column_stack([0 * t + 1000.0, 0 * t + 1000.0]))
    m = mx.compute_metrics(run, v)
    assert m['tyre_load_ratio_front'] == pytest.approx(1000.0 / (9.8 * (2 / 3 * 500 + 30)))
    assert m['tyre_load_ratio_rear'] == pytest.approx(1000.0 / float(static[1]))


def test_improvement_sign_conventions():
    passive = {'heave_acc_rms_mps2': 2.0, 'pitch_rate_peak_degps': 1.0,
               'heave_acc_fft_peak_hz': 1.0, 'force_ratio_front': 0.0, 'samples': 100,
               'ss_heave_acc_peak_mps2': 4.0, 'settling_time_s': math.nan}
    active = {'heave_acc_rms_mps2': 1.5, 'pitch_rate_peak_degps': 1.2,
              'heave_acc_fft_peak_hz': 2.0, 'force_ratio_front': 0.5, 'samples': 50,
              'ss_heave_acc_peak_mps2': 1.0, 'settling_time_s': 1.0}
    imp = mx.improvement(active, passive)
    assert imp == {'heave_acc_rms_mps2_improvement_pct': pytest.approx(25.0),  # better
                   'pitch_rate_peak_degps_improvement_pct': pytest.approx(-20.0),  # worse
                   'ss_heave_acc_peak_mps2_improvement_pct': pytest.approx(75.0)}
    assert mx.improvement(passive, passive)['heave_acc_rms_mps2_improvement_pct'] == 0.0
