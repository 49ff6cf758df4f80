"""The plant across vehicles (`halfcar_plant.lanes`, `graph.vector_block`; docs/kernels.md,
"The plant across vehicles"): its sin and cos, vehicles beyond the polynomial's bound and
non-finite ones bit for bit the scalar kernels, and the loop still vectorised."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from halfcar_bringup.run import graph
from halfcar_plant import jit, model
from halfcar_plant.integrators import rk4_halfcar_into
from halfcar_plant.rundata import RECORD_WIDTH


def ulps(points: int) -> dict:
    """Largest error of `model.poly_sincos` on a grid of |t| <= POLY_BOUND in ulps of the
    value, against libm and against long double (x87: 11 bits more); the share of the grid
    where it is libm's value bit for bit."""
    t = np.linspace(-model.POLY_BOUND, model.POLY_BOUND, points)
    got = np.array([model.poly_sincos(v) for v in t])
    lib = np.array([(math.sin(v), math.cos(v)) for v in t])
    tl = t.astype(np.longdouble)
    exact = np.stack([np.sin(tl), np.cos(tl)], axis=1)
    res = {}
    for j, name in enumerate(('sin', 'cos')):
        ok = lib[:, j] != 0.0
        ulp = np.spacing(np.abs(lib[ok, j]))
        res[name + '_libm'] = float(np.max(np.abs(got[ok, j] - lib[ok, j]) / ulp))
        res[name + '_exact'] = float(np.max(np.abs(
            (got[ok, j].astype(np.longdouble) - exact[ok, j]) / ulp)))
        res[name + '_equal'] = float(np.mean(got[:, j] == lib[:, j]))
    return res


def test_poly_sincos_within_an_ulp_of_libm_and_of_the_exact_value():
    """On a dense grid of the bound: at most 1 ulp from libm and 0.75 ulp from the long
    double value (measured 0.53 / 0.60; libm's own 0.51 / 0.50), libm's bits on most points
    (measured 99.6 % / 98.5 % on 200,001 points)."""
    u = ulps(20_001)
    assert u['sin_libm'] <= 1.0 and u['cos_libm'] <= 1.0, u
    assert u['sin_exact'] <= 0.75 and u['cos_exact'] <= 0.75, u
    assert u['sin_equal'] > 0.95 and u['cos_equal'] > 0.95, u


@pytest.mark.parametrize('t', [0.3500001, -0.4, 1.0, 3.0, -2.5, math.inf, math.nan])
def test_sincos_is_libm_beyond_the_bound(t):
    s, c = model.sincos(t)
    with np.errstate(invalid='ignore'):   # math.sin(inf) raises; numpy's is libm's NaN
        np.testing.assert_array_equal([s, c], [np.sin(t), np.cos(t)])


def test_sincos_is_the_polynomial_within_it():
    for t in (0.0, 1e-300, -0.01, 0.2, model.POLY_BOUND, -model.POLY_BOUND):
        assert model.sincos(t) == model.poly_sincos(t)


def random_cars(g: int, n: int, seed: int):
    """`g` random cars (Table 1 times U(0.8, 1.2)) on two random sines a wheel (up to 10 cm,
    0.5-8 Hz), a third pitched beyond the bound at t = 0 (up to 0.45 rad), one with a NaN
    state, one whose outputs overflow at once, one unstable (a negative tyre stiffness)."""
    rng = np.random.default_rng(seed)
    base = np.array([500.0, 910.0, 1.5, 1.5, 1e4, 1e4, 1e3, 1e3, 1e5, 1e5, 30.0, 30.0])
    c = base * rng.uniform(0.8, 1.2, (g, 12))
    x = np.zeros((g, 8))
    x[::3, 1] = rng.uniform(-0.45, 0.45, x[::3].shape[0])
    t = np.arange(n) * 1e-3
    road = np.empty((g, n, 4))
    for q in range(g):
        a, f, ph = rng.uniform(0.02, 0.1, 2), rng.uniform(0.5, 8.0, 2), rng.uniform(0, 6, 2)
        for j in range(2):
            road[q, :, j] = a[j] * np.sin(2 * np.pi * f[j] * t + ph[j])
            road[q, :, 2 + j] = a[j] * 2 * np.pi * f[j] * np.cos(2 * np.pi * f[j] * t + ph[j])
    x[1, 3] = math.nan
    x[2, 0] = 1e305
    c[4, 8] = -1e9
    x[4, 2] = 1e-2
    return x, c, road


def passive_block(x, c, road, dt=1e-3):
    """`graph.run_block` of passive cars: (states after, record rows, result)."""
    g, n = road.shape[:2]
    x = np.array(x, dtype=float)
    rec = np.zeros((g, n, RECORD_WIDTH))
    result = np.empty((g, 2), dtype=np.int64)
    gate = np.tile([0.0, 0.0, -math.inf, 0.0, 0.0], (g, 1))
    graph.run_block(0, np.zeros((g, 1)), np.zeros((g, 1)), np.ascontiguousarray(c), x,
                    np.zeros((g, 2)), gate, np.ascontiguousarray(road),
                    np.arange(g, dtype=np.int64), np.zeros(g, dtype=np.int64),
                    np.full(g, n, dtype=np.int64), dt, np.full(g, 0.02), np.full(g, 2500.0),
                    rec, np.zeros((g, n), dtype=np.int64), result)
    return x, rec, result


def scalar_reference(x0, c, road, dt=1e-3):
    """One passive car by the scalar kernels (`model.outputs_into`, `rk4_halfcar_into`), as
    the loop was before it went across vehicles: (state, record rows, steps, code)."""
    n = road.shape[0]
    x, out, xn, stages = np.array(x0, dtype=float), np.empty(16), np.empty(8), np.empty((4, 8))
    rec = np.zeros((n, RECORD_WIDTH))
    for i in range(n):
        if not np.all(np.isfinite(x)):
            return x, rec, i, int(np.flatnonzero(~np.isfinite(x))[0])
        w = np.array([0.0, 0.0, road[i, 0], road[i, 1]])
        model.outputs_into(x, w, c, out)
        if not np.all(np.isfinite(out)):
            return x, rec, i, 8 + int(np.flatnonzero(~np.isfinite(out))[0])
        rec[i] = np.concatenate([[i * dt], road[i], out, x, [0.0, 0.0]])
        rk4_halfcar_into(x, w, c, dt, xn, stages)
        x = xn.copy()
    return x, rec, n, -1


@pytest.mark.parametrize('g', [13, 16])
def test_every_vehicle_is_the_scalar_kernels_bit_for_bit(g):
    """A batch of 13 (8 vectorised lanes, 5 in the scalar remainder) or 16: each vehicle's
    record, state, steps and code equal to the scalar kernels' (the pitched ones go through
    `lanes.redo_*`, the non-finite ones stop where the scalar loop stops them)."""
    x, c, road = random_cars(g, 300, seed=g)
    got_x, got, res = passive_block(x, c, road)
    assert res[1, 1] == 3 and res[2, 1] == 8 and 0 < res[4, 0] < 300, res
    pitched = [q for q in range(g) if abs(x[q, 1]) > model.POLY_BOUND]
    assert pitched
    for q in range(g):
        want_x, want, steps, code = scalar_reference(x[q], c[q], road[q])
        assert (res[q, 0], res[q, 1]) == (steps, code), q
        np.testing.assert_array_equal(got[q, :steps], want[:steps], err_msg=str(q))
        np.testing.assert_array_equal(got_x[q], want_x, err_msg=str(q))


def test_a_vehicle_of_a_batch_is_its_batch_of_one():
    x, c, road = random_cars(16, 200, seed=3)
    got_x, got, res = passive_block(x, c, road)
    for q in range(16):
        one_x, one, one_res = passive_block(x[q:q + 1], c[q:q + 1], road[q:q + 1])
        np.testing.assert_array_equal(one_res[0], res[q])
        np.testing.assert_array_equal(one[0, :res[q, 0]], got[q, :res[q, 0]], err_msg=str(q))
        np.testing.assert_array_equal(one_x[0], got_x[q], err_msg=str(q))


@pytest.mark.skipif(not jit.COMPILED, reason='the assembly of the compiled loop')
def test_the_loop_across_vehicles_is_vectorised():
    """`run_block` compiled afresh (numba shows no assembly of cached code), `vector_block`
    in it: its divisions (two in the outputs, sixteen in RK4's four stages, a vehicle-step)
    are packed, 4 or 8 vehicles a register.  Guards numba's internal `noalias` flag
    (`jit.allow_noalias`): without it LLVM needs a run-time overlap check for every pair of
    rows and gives up."""
    import numba
    passive_block(*random_cars(8, 2, seed=1)[:3])
    sig = graph.run_block.signatures[0]
    fresh = numba.njit(nogil=True)(graph.run_block.py_func)
    fresh.compile(sig)
    asm = fresh.inspect_asm(sig)
    packed = len(re.findall(r'\bvdivpd\s+[^\n]*%[yz]mm', asm))
    assert packed >= 8, f'{packed} packed divisions: the loop across vehicles is not vectorised'
