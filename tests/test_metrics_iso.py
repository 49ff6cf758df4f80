"""ISO 2631-1 dose, road holding and effort metrics (metrics/dose.py) against known answers."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from halfcar_bringup.metrics import compute as mx
from halfcar_bringup.metrics import dose
from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_bringup.metrics.bag import bag_metrics
from halfcar_bringup.metrics.weighting import WkFilter, wk_filtered, wk_sos
from halfcar_bringup.metrics.window_pass import NWINDOW, WindowStats, window_pass
from halfcar_bringup.run import runner
from halfcar_bringup.run.recorded import recorded_speed
from halfcar_bringup.run.runner import Sinks
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies import tables
from halfcar_plant.model import VehicleParams
from halfcar_plant.rundata import RunData

DT = 1e-3

NEW_KEYS = tuple(dose.dose_keys(np.zeros(dose.NSTATS), DT, [1.0, 1.0], 1.0, 0.0))

# ISO 2631-1:1997 Table 4, We (rotational) weighting factors x 1000 at the nominal
# one-third-octave centre frequencies 0.1-80 Hz
ISO_WE_TABLE = {0.1: 62.5, 0.125: 97.5, 0.16: 159, 0.2: 245, 0.25: 368, 0.315: 536,
                0.4: 723, 0.5: 862, 0.63: 939, 0.8: 941, 1.0: 880, 1.25: 772, 1.6: 632,
                2.0: 512, 2.5: 409, 3.15: 323, 4.0: 253, 5.0: 202, 6.3: 160, 8.0: 125,
                10.0: 100, 12.5: 80.1, 16.0: 62.5, 20.0: 50.0, 25.0: 39.9, 31.5: 31.6,
                40.0: 24.7, 50.0: 19.4, 63.0: 14.8, 80.0: 10.5}


@pytest.mark.parametrize('f, factor', sorted(ISO_WE_TABLE.items()))
def test_we_magnitude_matches_iso_table_within_a_tenth_of_a_db(f, factor):
    """Measured: 0.031 dB at most (8 Hz)."""
    assert abs(20 * math.log10(abs(mx.we_response(f)) / (factor / 1000))) < 0.1


@pytest.mark.parametrize('f', [0.5, 1.0, 2.0, 8.0, 16.0, 31.5, 80.0])
def test_we_filter_steady_state_gain_matches_the_weighting(f):
    """Measured: 2e-7 to 2 Hz, 2e-4 at 8 Hz, 8e-4 at 16, 0.27 % at 31.5, 1.4 % at 80 (the
    bilinear transform's frequency compression away from the 1 Hz prewarp, docs/metrics.md)."""
    t = np.arange(20_000) * DT
    y = wk_filtered(np.sin(2 * np.pi * f * t), DT, mx.WE_PARAMS)
    gain = mx.rms(y[10_000:]) * math.sqrt(2)
    tol = 1e-5 if f <= 2 else 3e-4 if f <= 8 else 1e-3 if f <= 16 else 3e-3 if f <= 40 else 1.5e-2
    assert gain == pytest.approx(abs(mx.we_response(f)), rel=tol)


def test_we_is_three_stable_sections():
    sos = wk_sos(DT, mx.WE_PARAMS)
    assert sos.shape == (3, 6)
    for row in sos:
        assert np.all(np.abs(np.roots([1.0, row[4], row[5]])) < 1.0)


# ------------------------------------------------------------------ closed forms


def _stream(x, block=333):
    """The dose statistics of `x` (as both weighted signals), fed in blocks."""
    n = x.size
    w = WindowStats(DT, [1.0, 1.0], 1.0)
    zero = np.zeros((n, 4))
    for i in range(0, n, block):
        part = RunData(**{f.name: zero[i:i + block, :2] for f in fields(RunData)
                          if f.name not in ('t', 'heave_acc', 'pitch_acc', 'velocity')},
                       t=np.zeros(min(block, n - i)), heave_acc=x[i:i + block],
                       pitch_acc=x[i:i + block], velocity=zero[i:i + block])
        w.add(part, x[i:i + block], x[i:i + block])
    return dose.dose_keys(w.dst, DT, [1.0, 1.0], None, float(w.wst[14]))


def _check(x, vdv, mtvv, crest, rel):
    assert dose.vdv(x, DT) == pytest.approx(vdv, rel=rel)
    assert dose.mtvv(x, DT) == pytest.approx(mtvv, rel=rel)
    assert dose.crest_factor(x) == pytest.approx(crest, rel=rel)
    m = _stream(x)
    for sig in ('heave_acc_wk', 'pitch_acc_we'):
        assert m[f'{sig}_vdv_{"mps175" if sig[0] == "h" else "radps175"}'] == pytest.approx(
            vdv, rel=rel)
        assert m[f'{sig}_mtvv_{"mps2" if sig[0] == "h" else "radps2"}'] == pytest.approx(
            mtvv, rel=rel)
        assert m[f'{sig}_crest_factor'] == pytest.approx(crest, rel=rel)


@pytest.mark.parametrize('f, seconds', [(1.0, 10.0), (5.0, 7.0), (2.0, 2.5)])
def test_sine_vdv_mtvv_crest_closed_forms(f, seconds):
    """A sin(2 pi f t) over T, f whole and T whole periods (so is every 1 s window): the
    sums of sin^4 and sin^2 over whole periods of N >= 5 samples are exactly 3N/8 and N/2,
    so VDV = A (3T/8)^(1/4), MTVV = A/sqrt2, crest factor sqrt2 (1/(4f) is a sample)."""
    A = 0.7
    t = np.arange(int(round(seconds / DT))) * DT
    x = A * np.sin(2 * np.pi * f * t)
    _check(x, A * (3 * seconds / 8) ** 0.25, A / math.sqrt(2), math.sqrt(2), rel=1e-12)


def test_constant_closed_forms():
    c, seconds = -1.3, 4.0
    x = np.full(int(seconds / DT), c)
    _check(x, abs(c) * seconds ** 0.25, abs(c), 1.0, rel=1e-12)


def test_short_record_takes_the_signal_as_zero_before_it():
    """0.4 s of a constant c: the running RMS over the 1 s window is c sqrt(0.4)."""
    c = 2.0
    x = np.full(400, c)
    _check(x, c * 0.4 ** 0.25, c * math.sqrt(0.4), 1.0, rel=1e-12)


def test_single_pulse_closed_forms():
    """A pulse of height A and width D inside T: VDV = A D^(1/4), MTVV = A sqrt(D / 1 s),
    crest factor sqrt(T / D)."""
    A, D, T = 5.0, 0.05, 3.0
    x = np.zeros(int(T / DT))
    x[1234:1234 + int(D / DT)] = A
    _check(x, A * D ** 0.25, A * math.sqrt(D), math.sqrt(T / D), rel=1e-12)


def test_the_running_rms_sees_a_burst_the_rms_averages_away():
    """Two 1 s bursts in 20 s: MTVV is the burst's RMS, the overall RMS a tenth in power."""
    t = np.arange(20_000) * DT
    x = np.where((t >= 3) & (t < 4) | (t >= 12.5) & (t < 13.5), np.sin(2 * np.pi * 5 * t), 0.0)
    assert dose.mtvv(x, DT) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert mx.rms(x) == pytest.approx(1 / math.sqrt(2) / math.sqrt(10), rel=1e-9)
    assert _stream(x)['heave_acc_wk_mtvv_mps2'] == pytest.approx(dose.mtvv(x, DT), rel=1e-12)


# ------------------------------------------------------------ travel, road holding, effort


def _run(n, **signals) -> RunData:
    t = np.arange(n) * DT
    data = {f.name: np.zeros((n, 4 if f.name in ('position', 'velocity') else 2))
            for f in fields(RunData)}
    data.update(t=t, heave_acc=np.zeros(n), pitch_acc=np.zeros(n))
    for k, fn in signals.items():
        data[k] = np.asarray(fn(t), dtype=float)
    return RunData(**data)


def _both(run, v, speed):
    """compute_metrics and the accumulator (blocks of 700) of one run."""
    acc = MetricsAccumulator(v, DT, samples=len(run), speed=speed)
    for i in range(0, len(run), 700):
        acc.write_block(RunData(**{f.name: getattr(run, f.name)[i:i + 700]
                                   for f in fields(RunData)}))
    return mx.compute_metrics(run, v, speed=speed, dt=DT), acc.result()


def test_energy_per_km_of_a_constant_force_on_a_linear_deflection():
    """u = F, d = d0 + w t: |u d'| = |F w| throughout, E = |F w| T over V T metres, so
    energy per km = 1000 |F w| / V; force RMS |F|, force rate 0 after a ramp of known slope."""
    F, w, V, n = np.array([-800.0, 300.0]), np.array([0.02, -0.05]), 12.0, 5000
    ramp = np.minimum(np.arange(n) * DT, 0.1) / 0.1   # 0 -> 1 over 0.1 s: slope F / 0.1 s
    run = _run(n, force=lambda t: np.outer(ramp, F),
               deflection=lambda t: 0.01 + np.outer(t, w),
               deflection_rate=lambda t: np.tile(w, (t.size, 1)))
    power = np.abs(F * w)
    for m in _both(run, VehicleParams(), V):
        for c, name in enumerate(('front', 'rear')):
            mean = (np.sum(ramp) * power[c]) / n
            assert m[f'power_mean_w_{name}'] == pytest.approx(mean, rel=1e-12)
            assert m[f'force_rate_peak_nps_{name}'] == pytest.approx(abs(F[c]) / 0.1,
                                                                     rel=1e-9)
            assert m[f'force_rms_n_{name}'] == pytest.approx(
                abs(F[c]) * math.sqrt(np.mean(ramp ** 2)), rel=1e-12)
            d = 0.01 + np.arange(n) * DT * w[c]
            assert m[f'deflection_rms_m_{name}'] == pytest.approx(
                math.sqrt(np.mean(d ** 2)), rel=1e-12)
        assert m['power_mean_w'] == pytest.approx(np.sum(ramp) * power.sum() / n, rel=1e-12)
        assert m['energy_per_km_jpkm'] == pytest.approx(
            1000 * np.sum(ramp) * DT * power.sum() / (V * n * DT), rel=1e-12)
    # the constant part alone: exactly |F w| per corner
    steady = _run(n, force=lambda t: np.tile(F, (t.size, 1)),
                  deflection_rate=lambda t: np.tile(w, (t.size, 1)))
    m = mx.compute_metrics(steady, VehicleParams(), speed=V, dt=DT)
    assert m['energy_per_km_jpkm'] == pytest.approx(1000 * power.sum() / V, rel=1e-12)
    assert m['force_rate_peak_nps_front'] == 0.0


def test_energy_per_km_is_nan_without_a_speed():
    run = _run(100, force=lambda t: np.ones((t.size, 2)))
    assert all(math.isnan(m['energy_per_km_jpkm']) for m in _both(run, VehicleParams(), None))


def test_mean_power_of_quadrature_sines():
    """u = F sin, d' = W cos (whole periods): mean |u d'| = F W mean|sin 2x| / 2, which is
    F W / pi for the integral and, sampled M = 250 times per half period of |sin 2x|,
    exactly (F W / 2) cot(pi / 2M) / M (the sum of sin(pi k / M) over k < M)."""
    F, W = 1500.0, 0.2
    run = _run(10_000, force=lambda t: np.column_stack([F * np.sin(2 * np.pi * t)] * 2),
               deflection_rate=lambda t: np.column_stack([W * np.cos(2 * np.pi * t)] * 2))
    m = mx.compute_metrics(run, VehicleParams(), speed=5.0, dt=DT)
    M = 250
    assert m['power_mean_w_front'] == pytest.approx(F * W / 2 / math.tan(math.pi / (2 * M)) / M,
                                                    rel=1e-12)
    assert m['power_mean_w_front'] == pytest.approx(F * W / math.pi, rel=2e-5)
    assert m['force_rate_peak_nps_front'] == pytest.approx(2 * math.pi * F, rel=1e-4)


def test_tyre_rms_and_lift_off_share_of_a_sine():
    """Dynamic load 1.5 F_stat sin: RMS ratio 1.5/sqrt2; the wheel lifts (load below minus
    static) while sin < -2/3, a share (pi - 2 asin(2/3)) / (2 pi) of the time; sampled
    1000 times a period, the samples k strictly inside 500 + 1000 asin(2/3) / 2 pi < k <
    1000 - 1000 asin(2/3) / 2 pi of every period."""
    v = VehicleParams(a=1.0, b=2.0)
    static = np.asarray(v.static_tyre_load)
    run = _run(10_000, tyre_load=lambda t: np.outer(1.5 * np.sin(2 * np.pi * t), static))
    share = (math.pi - 2 * math.asin(2 / 3)) / (2 * math.pi)
    edge = 1000 * math.asin(2 / 3) / (2 * math.pi)
    sampled = (math.floor(1000 - edge) - math.ceil(500 + edge) + 1) / 1000
    for m in _both(run, v, 5.0):
        for name in ('front', 'rear'):
            assert m[f'tyre_load_rms_ratio_{name}'] == pytest.approx(1.5 / math.sqrt(2),
                                                                      rel=1e-9)
            assert m[f'tyre_liftoff_share_{name}'] == pytest.approx(sampled, rel=1e-12)
            assert m[f'tyre_liftoff_share_{name}'] == pytest.approx(share, abs=1e-3)
            assert m[f'tyre_load_ratio_{name}'] == pytest.approx(1.5, rel=1e-6)
    # compression beyond twice the static load is not lift-off
    pressed = _run(1000, tyre_load=lambda t: np.outer(np.full(t.size, 1.5), static))
    assert mx.compute_metrics(pressed, v)['tyre_liftoff_share_front'] == 0.0


# -------------------------------------------------------------- streaming = one-shot


@pytest.fixture(scope='module')
def random_run():
    spec = RunSpec.from_sources('mfaflc', 'random', 5.0)
    result = runner.run(spec, Sinks(keep_data=True))
    return spec, result


def _feed(spec, data, block, steady):
    acc = MetricsAccumulator(spec.build()[1].params, spec.dt, steady, samples=len(data),
                             speed=spec.speed)
    for i in range(0, len(data), block):
        acc.write_block(RunData(**{f.name: getattr(data, f.name)[i:i + block]
                                   for f in fields(RunData)}))
    return acc.result()


def test_streaming_equals_one_shot_for_every_new_key(random_run):
    """A 5 s MFAFLC random run (five MTVV windows, ring wraps) with a steady-state window
    from 2.5 s: every new key of the accumulator, for blocks of 1 (the first 1.2 s), 777
    and 5000 samples, is the same number; and compute_metrics (numpy sums, cumulative sums
    for the running RMS) agrees to 1e-12 relative."""
    spec, result = random_run
    data = result.data
    head = RunData(**{f.name: getattr(data, f.name)[:1200] for f in fields(RunData)})
    keys = NEW_KEYS + tuple('ss_' + k for k in NEW_KEYS)
    by_block = {b: _feed(spec, data, b, 2.5) for b in (777, 5000)}
    for k in keys:
        assert by_block[777][k] == by_block[5000][k] or (
            math.isnan(by_block[777][k]) and math.isnan(by_block[5000][k])), k
    assert {k: _feed(spec, head, 1, None)[k] for k in NEW_KEYS} == {
        k: _feed(spec, head, 600, None)[k] for k in NEW_KEYS}
    ref = mx.compute_metrics(data, spec.build()[1].params, 2.5, speed=spec.speed, dt=spec.dt)
    got = by_block[777]
    checked = 0
    for k in keys:
        if ref[k] == 0.0:   # lift-off shares on this road
            assert got[k] == 0.0, k
            continue
        assert got[k] == pytest.approx(ref[k], rel=1e-12), k
        checked += 1
    assert checked >= len(keys) - 4
    # the run's own accumulator (runner.run, graph blocks) gives the same numbers
    for k in NEW_KEYS:
        assert result.metrics[k] == pytest.approx(ref[k], rel=1e-12), k
    assert result.metrics['energy_per_km_jpkm'] == pytest.approx(
        1000 * result.metrics['power_mean_w'] / 5.0, rel=1e-15)


def test_the_compiled_pass_equals_its_python_source_and_the_numpy_sums():
    """`window_pass` compiled against its own source run as Python (NUMBA_DISABLE_JIT's
    path), weighing its input through the Wk and We filters; its dose slots against
    `one_shot_stats` of the weighted signals, its running peaks and sums against numpy's,
    and the filters' outputs and states against `WkFilter.filter`."""
    py = getattr(window_pass, 'py_func', window_pass)
    rng = np.random.default_rng(3)
    n = 2500
    heave, pitch, rate = (rng.normal(size=n) for _ in range(3))
    defl, drate, tyre, force = (rng.normal(size=(n, 2)) for _ in range(4))
    lift = np.array([-1.0, -0.5])
    out = []
    for fn in (window_pass, py):
        fa, fb = WkFilter(DT, mx.WK_PARAMS), WkFilter(DT, mx.WE_PARAMS)
        wk, we, hc, pc = (np.empty(n) for _ in range(4))
        wst, dst = np.zeros(NWINDOW), np.zeros(dose.NSTATS)
        ring, pos = np.zeros((2, 1000)), np.zeros(1, np.int64)
        fn(fa.sos, fa.zi, fb.sos, fb.zi, True, wk, we, heave, pitch, rate, defl, drate, tyre,
           force, lift, 1.5, wst, dst, ring, pos, hc, pc)
        out.append((wst, dst, wk, we, fa.zi, fb.zi))
    for a, b in zip(*out):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=0)
    wst, dst, wk, we, za, zb = out[0]
    fa, fb = WkFilter(DT, mx.WK_PARAMS), WkFilter(DT, mx.WE_PARAMS)
    np.testing.assert_array_equal(wk, fa.filter(heave))
    np.testing.assert_array_equal(we, fb.filter(pitch))
    np.testing.assert_array_equal(za, fa.zi)
    np.testing.assert_array_equal(zb, fb.zi)
    ref = dose.one_shot_stats(DT, wk, we, defl, drate, tyre, force, lift)
    np.testing.assert_allclose(dst[:19], ref[:19], rtol=1e-12)
    assert dst[23] == n
    sat = np.abs(force) >= 1.5
    want = [np.sum(heave ** 2), np.sum(pitch ** 2), *np.abs([heave, pitch, rate]).max(axis=1),
            *np.abs(defl).max(axis=0), *np.abs(tyre).max(axis=0), *np.abs(force).max(axis=0),
            *sat.sum(axis=0), np.any(sat, axis=1).sum(), np.sum(wk ** 2)]
    np.testing.assert_allclose(wst, want, rtol=1e-12)
    assert 0 < wst[13] < wst[11] + wst[12]   # both corners saturate, not always together


# ------------------------------------------------------------------- where they show


def test_road_speed_reaches_the_run_a_replay_and_a_bag():
    """The random preset drives at 5 m/s: a run, a replay of its reference bag and
    ``halfcar metrics`` of that bag all know it (energy per km = 1000 P / V)."""
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'reference' / 'mfaflc_random'
    assert RunSpec.from_bag(bag, 'pid').speed == 5.0
    m = bag_metrics(bag)
    assert m['power_mean_w'] > 0
    assert m['energy_per_km_jpkm'] == pytest.approx(1000 * m['power_mean_w'] / 5.0, rel=1e-15)
    assert RunSpec.from_sources('pid', 'random', 1.0).speed == 5.0
    assert RunSpec.from_sources('pid', 'bump', 1.0, road_params={'speed': 9.0}).speed == 9.0
    assert recorded_speed({'halfcar.road_parameters': '{"speed": 7.5}'}) == 7.5
    assert recorded_speed({}) is None
    assert recorded_speed({'halfcar.road_parameters': 'not json'}) is None


def test_crest_factors_are_not_improvements_and_tables_show_the_new_keys(random_run):
    spec, result = random_run
    m = result.metrics
    passive = {k: v * 2 for k, v in m.items() if isinstance(v, float)}
    imp = mx.improvement(m, passive)
    assert 'heave_acc_wk_vdv_mps175_improvement_pct' in imp
    assert not any('crest' in k for k in imp)
    md = tables.markdown({('random', 'mfaflc'): (m, None)})
    assert 'VDV z̈c [m/s^1.75]' in md and 'mean |u ḋ| [W]' in md
    assert tables.fmt(m['energy_per_km_jpkm']) in md
