"""The plant across vehicles of benchmarks/simd_plant.py (docs/kernels.md, "The plant across
vehicles, measured"): its polynomial sin and cos, its agreement with today's loop
(`graph.run_block`), and each vehicle of a batch being its batch of one, bit for bit."""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / 'benchmarks'


@pytest.fixture(scope='module')
def simd():
    """The benchmark's kernels and its helpers (benchmarks/ is not a package)."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        return importlib.import_module('simd_plant'), importlib.import_module('bench_simd_plant')
    finally:
        sys.path.remove(str(BENCHMARKS))


def cars(bench, g: int, n: int, seed: int):
    """Random cars on random roads, some pitched beyond the polynomial's bound at t = 0 (their
    first steps go through the scalar pass), one with a NaN state, one whose outputs overflow
    at once and one made unstable (a negative tyre stiffness) that overflows after a while."""
    x, c, road = bench.random_cars(g, n, seed=seed, amp=0.1, pitch=0.45)
    x[1, 3] = math.nan
    x[2, 0] = 1e305
    c[4, 8] = -1e9
    x[4, 2] = 1e-2
    return x, c, road


def test_sincos_within_an_ulp_of_libm_and_of_the_exact_value(simd):
    """On a dense grid of |t| <= POLY_BOUND: at most 1 ulp from libm and 0.75 ulp from the
    long double value (measured 0.53 / 0.60; libm's own 0.51 / 0.50)."""
    _, bench = simd
    u = bench.ulps(points=20_001)
    assert u['sin_libm'] <= 1.0 and u['cos_libm'] <= 1.0, u
    assert u['sin_exact'] <= 0.75 and u['cos_exact'] <= 0.75, u
    assert u['sin_equal'] > 0.95 and u['cos_equal'] > 0.95, u


@pytest.mark.parametrize('order', [0, 1, 2], ids=['fused', 'staged', 'split'])
def test_the_block_is_todays_loop_but_for_the_last_bits(simd, order):
    """Against `graph.run_block` on the same cars: the same steps and non-finite codes (one
    at step 0 on a state, one on an output, one later), every record row and final state
    within 1e-15 of its column's range (measured 1.3e-16), and the steps that ran entirely
    on libm (the first, pitched beyond the bound) bit for bit."""
    plant, bench = simd
    x, c, road = cars(bench, 11, 300, seed=7)
    want_x, want, res = bench.run_today(x, c, road, 1e-3)
    got_x, got, steps, code = plant.run_simd(x, c, road, 1e-3, order)
    np.testing.assert_array_equal(steps, res[:, 0])
    np.testing.assert_array_equal(code, res[:, 1])
    assert code[1] == 3 and code[2] == 8 and 0 < steps[4] < 300, (steps, code)
    span = np.ptp(want[:, :, 1:][res[:, 0] == 300].reshape(-1, 30), axis=0)
    for q in range(11):
        n = steps[q]
        np.testing.assert_array_equal(got[q, :n, 0], want[q, :n, 0])
        assert np.all(np.abs(got[q, :n, 1:] - want[q, :n, 1:]) <= 1e-15 * span), q
        np.testing.assert_allclose(got_x[q], want_x[q], rtol=0, atol=1e-15 * span[20:28].max())
    pitched = [q for q in range(11) if abs(x[q, 1]) > plant.POLY_BOUND and steps[q] > 0]
    assert pitched
    for q in pitched:
        np.testing.assert_array_equal(got[q, 0], want[q, 0])


@pytest.mark.parametrize('order', [0, 1, 2], ids=['fused', 'staged', 'split'])
@pytest.mark.parametrize('g', [13, 16])
def test_each_vehicle_is_its_batch_of_one_bit_for_bit(simd, order, g):
    """Lane q of a batch of 13 (8 vectorised lanes, 5 in the scalar remainder) or 16 (all
    vectorised) against the same block on that vehicle alone (below the vector width: the
    scalar loop): record and state equal, the flagged and the non-finite lanes included."""
    plant, bench = simd
    x, c, road = cars(bench, g, 200, seed=g)
    got_x, got, steps, code = plant.run_simd(x, c, road, 1e-3, order)
    for q in range(g):
        one_x, one, one_steps, one_code = plant.run_simd(x[q:q + 1], c[q:q + 1], road[q:q + 1],
                                                         1e-3, order)
        assert (one_steps[0], one_code[0]) == (steps[q], code[q]), q
        n = steps[q]
        np.testing.assert_array_equal(one[0, :n], got[q, :n], err_msg=str(q))
        np.testing.assert_array_equal(one_x[0], got_x[q], err_msg=str(q))
