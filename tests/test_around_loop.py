"""The shortcuts around the compiled loop (issue 20) give the bits and bytes of the code they
replace: results.csv rows, the FFT peak on the band's bins, the ESO's cached transition, one
VehicleParams per plant values, one spec per sweep point group (docs/kernels.md, "Around the
loop")."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from halfcar_bringup.metrics import compute
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies import study_dir, sweep
from halfcar_controller.eso import LinearESO


def _dictwriter_bytes(header, rows) -> str:
    """results.csv as `ResultsFile` first wrote it: csv.DictWriter, the old cell rule."""
    def cell(v):
        if isinstance(v, float):
            return repr(v) if math.isfinite(v) else ('nan' if math.isnan(v) else repr(v))
        return str(v)
    f = io.StringIO(newline='')
    w = csv.DictWriter(f, header, restval='', extrasaction='ignore')
    w.writeheader()
    for r in rows:
        w.writerow({k: cell(v) for k, v in r.items()})
    return f.getvalue()


def test_results_rows_are_the_bytes_of_the_dictwriter(tmp_path):
    rng = np.random.default_rng(7)
    specials = [math.nan, math.inf, -math.inf, -0.0, 0.0, 1e-310, 5e-324, 1e300,
                np.float64(math.nan), np.float64(2.5), 3, True, 'limit: a, "b"', None]
    rows = []
    for i in range(40):
        row = {'controller': 'pid', 'case': f'c{i}', 'status': 'ok',
               'x': float(rng.normal() * 10.0 ** rng.integers(-300, 300)),
               'y': specials[i % len(specials)]}
        if i % 7 == 3:
            row['late'] = float(rng.normal())   # widens the header: the file is rewritten
        if i % 5 == 1:
            del row['x']                        # a missing cell is empty
        rows.append(row)
    f = study_dir.ResultsFile(tmp_path / 'r.csv', ('controller', 'case'))
    for a in range(0, len(rows), 6):
        f.append(rows[a:a + 6])
    got = (tmp_path / 'r.csv').read_bytes().decode()
    assert got == _dictwriter_bytes(f.header, rows)   # each row once, in the order written
    f.rewrite_in_order(reversed(list(f.done)))
    assert (tmp_path / 'r.csv').read_bytes().decode() == _dictwriter_bytes(f.header, rows[::-1])
    assert 'late' in f.header and got.count('\r\n') == len(rows) + 1


def _fft_peak_before(signal, dt, f_lo, f_hi):
    """`compute.fft_peak` as it was: |X| of every bin, the band picked after."""
    x = np.asarray(signal, dtype=float)
    n = x.size
    if n < 2:
        return math.nan, math.nan
    win = np.hanning(n)
    amp = 2 * np.abs(np.fft.rfft((x - x.mean()) * win)) / win.sum()
    f = np.fft.rfftfreq(n, dt)
    band = np.flatnonzero((f >= f_lo) & (f <= f_hi))
    if band.size == 0:
        return math.nan, math.nan
    k = band[np.argmax(amp[band])]
    return float(f[k]), float(amp[k])


@pytest.mark.parametrize('n', [1, 2, 97, 1000, 10000])
def test_fft_peak_on_the_band_bins_only_is_the_full_spectrum_peak(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    x = np.sin(2 * np.pi * 1.3 * t) + rng.normal(size=n)
    tied = np.ones(n)               # every band bin equal: the first one wins in both
    for sig in (x, tied, np.where(np.arange(n) == n // 2, np.nan, x)):
        for band in ((0.5, 2.0), (0.0, 500.0), (600.0, 700.0)):
            with np.errstate(invalid='ignore'):   # n = 2: the Hann window is zero
                got = compute.fft_peak(sig, 1e-3, *band)
                want = _fft_peak_before(sig, 1e-3, *band)
            assert np.array_equal(got, want, equal_nan=True), (n, band)


def test_the_eso_transition_is_the_matrix_exponential_and_not_shared():
    """The cached transition's observer block is exp(A dt) of the observer's own matrix
    (scipy's expm, an independent reference), and each observer's arrays are its own."""
    from scipy.linalg import expm

    alpha, w0, dt = 1.0 / 400.0, 150.0, 1e-3
    a, b = LinearESO(alpha, w0, dt), LinearESO(alpha, w0, dt)
    A = np.array([[-2 * w0, 1.0], [-w0 ** 2, 0.0]])
    np.testing.assert_allclose(a.ad, expm(A * dt), rtol=1e-13, atol=1e-15)
    e = a.ad[0, 0]
    a.ad[0, 0] = 99.0                      # one observer's arrays are its own
    assert b.ad[0, 0] == e and LinearESO(alpha, w0, dt).ad[0, 0] == e
    assert not np.array_equal(LinearESO(alpha, 2 * w0, dt).ad, b.ad)


def test_equal_plant_values_share_one_vehicle_and_different_ones_do_not():
    base = RunSpec.from_sources('passive', 'random', 0.01)
    p1, p2 = base.build()[1], base.with_seed(9).build()[1]
    assert p1.params is p2.params and p1 is not p2
    heavy = RunSpec.from_sources('passive', 'random', 0.01, plant={'sprung_mass': 520.0})
    p3 = heavy.build()[1]
    assert p3.params is not p1.params and float(p3.params.M) == 520.0


def test_a_study_builds_each_group_once_and_its_seeds_are_the_points_own():
    study = sweep.Study(('pid',), 'random', sweep.parse_grid(['road_node.speed=5,10']),
                        sweep.parse_seeds('3:5'), 0.05)
    study.validate()
    points = list(study.points())
    first = study.group_spec(points[0])
    assert all(study.group_spec(p) is first for p in points[:3])
    assert study.group_spec(points[3]) is not first
    for p in points:
        own = study.spec(p)
        assert study.group_spec(p).with_seed(p.seed).nodes == own.nodes
