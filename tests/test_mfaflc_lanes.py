"""MFAFLC across vehicles (`halfcar_controller.mfaflc_lanes`): each column of a call steps
with the bits of `mfaflc_step` on its row, whatever its parameters and however many
vehicles share the call, and the loops across vehicles are vectorised."""

from __future__ import annotations

import collections
import re

import numpy as np
import pytest

from halfcar_controller import mfaflc_lanes as ml
from halfcar_controller.mfaflc import P_FIXED, S_FIXED, mfaflc_step
from halfcar_plant import jit

from halfcar_bringup.run.spec import RunSpec


def controller_rows(rng, G: int):
    """Parameter and state rows of G MFAFLC controllers of random settings, each after its
    first (initialising) step; the settings reach every branch of the law: travel
    protection that acts, saturation (a low force limit), grades outside `exp_neg`'s domain
    (narrow sets), the low-pass on or off, the adaptation strong or off."""
    rows_p, rows_s = [], []
    for q in range(G):
        params = {'travel_start': float(rng.choice([0.005, 0.07])),
                  'travel_protection': bool(rng.integers(2)),
                  'force_limit': float(rng.choice([150.0, 2500.0])),
                  'fuzzy_sigma_ratio': float(rng.choice([0.08, 0.5])),
                  'fo_filter_hz': float(rng.choice([0.0, 50.0])),
                  'gamma': float(rng.choice([0.0, 1e4, 1e6])),
                  'alpha': float(rng.uniform(5, 15))}
        spec = RunSpec.from_sources('mfaflc', 'random', 0.1, controller_params=params)
        _, _, ctrl = spec.build()
        _, p, s = ctrl.kernel_args(0.001)
        mfaflc_step(p, s, rng.normal(0, 0.02, 10), 0.001, np.zeros(2))
        rows_p.append(p)
        rows_s.append(s.copy())
    return np.array(rows_p), np.array(rows_s)


def measurements(rng, G: int, cols: int) -> np.ndarray:
    """Outputs rows (16, cols): G vehicles' random measurements (deflections up to 0.1 m, so
    the travel reference acts), zeros in the padding columns."""
    Y = np.zeros((16, cols))
    Y[2:12, :G] = rng.normal(0, 0.03, (10, G)) * rng.choice([0.1, 1.0, 3.0], (10, G))
    return Y


@pytest.mark.parametrize('G', [3, 5, 8, 11, 16])
def test_each_column_steps_with_the_bits_of_mfaflc_step(G):
    rng = np.random.default_rng(G)
    cp, cs = controller_rows(rng, G)
    ref = cs.copy()
    cols = ml.columns(G)
    assert cols % 8 == 0 and cols >= G
    # the per-vehicle arrays are views of longer ones whose tails would tempt a read past G
    # (as the padding columns are): a vehicle's row to copy in, a force slot to write
    tail = 16
    lanes_buf = np.arange(G + tail) % G
    how_buf = np.full(G + tail, ml.SCALAR_FIRST)
    how_buf[:G] = ml.LANES
    U_buf = np.zeros((2, G + tail))
    lanes, how, U = lanes_buf[:G], how_buf[:G], U_buf[:, :G]
    PT, ST, W = np.empty((P_FIXED, cols)), np.zeros(S_FIXED * ml.LP), np.zeros(ml.W_ROWS * ml.LP)
    cov = np.zeros(G, dtype=np.int64)
    ml.columns_in(cp, cs, lanes, PT, ST, cov)
    assert cov.all()
    u = np.zeros(2)
    grew = 0
    for step in range(300):
        Y = measurements(rng, G, cols)
        ml.lanes_step(cp, cs, lanes, PT, ST, tuple(Y), W, U, how, 0.001, np.empty(2),
                      np.empty(4))
        for q in range(G):
            mfaflc_step(cp[q], ref[q], Y[2:12, q].copy(), 0.001, u)
            assert U[0, q] == u[0] and U[1, q] == u[1], (step, q)
            row = np.empty(ref.shape[1])
            ml.to_row(ST, q, row)
            np.testing.assert_array_equal(row[:S_FIXED], ref[q, :S_FIXED], err_msg=str((step, q)))
            grew += int(np.abs(ref[q, 24:74]).max() > 0.0)
        # the GL sums' histories, in the rows, went the same way too
        np.testing.assert_array_equal(cs[:, S_FIXED:-108], ref[:, S_FIXED:-108])
    assert grew > 0   # the adaptation did move some consequents
    assert not U_buf[:, G:].any()   # nothing written past the vehicles
    # the padding columns stayed exactly at rest
    for q in range(G, cols):
        col = np.array([ST[v * ml.LP + q] for v in range(S_FIXED)])
        assert col[0] == 1.0 and not col[1:].any()


def test_the_branches_were_reached():
    """The settings of `controller_rows` do reach saturation, travel protection and grades
    outside exp_neg's domain (else the test above would prove less than it says)."""
    rng = np.random.default_rng(8)
    cp, cs = controller_rows(rng, 8)
    saturated = travel = outside = 0
    for _ in range(300):
        Y = measurements(rng, 8, 8)
        for q in range(8):
            s = cs[q]
            u = np.zeros(2)
            mfaflc_step(cp[q], s, Y[2:12, q].copy(), 0.001, u)
            saturated += int(np.abs(u).max() >= cp[q, 1])
            travel += int(cp[q, 2] != 0 and np.abs(Y[8:10, q]).max() > cp[q, 3])
            for i in range(2):
                for x, g, c, lo, hi in ((s[3 + i], cp[q, 15], cp[q, 22:27], cp[q, 17], cp[q, 19]),):
                    d = np.clip(x * g, lo, hi) - c
                    outside += int((-(d * d) < -708.0).any())
    assert saturated and travel and outside


def test_one_or_two_vehicles_or_more_than_lp_are_stepped_by_the_scalar_kernel():
    assert [ml.columns(G) for G in (1, 2, 3, 8, 9, 16, 17)] == [0, 0, 8, 8, 16, 16, 0]


@pytest.mark.skipif(not jit.COMPILED, reason='the assembly of the compiled loops')
def test_the_loops_across_vehicles_are_vectorised():
    """The three loops' kernels compiled afresh on their own with their options
    (``kernel(vector=True, nrt=False)``; numba shows no assembly of cached code): packed
    (ymm or zmm) are the front's travel clamps, the grades' rounding in `exp_neg`, the four
    normalisations' divisions, and the adaptive law's projection (a min and a
    max for each of a row's five consequents, in both loops' rows).  Each fails when its loop
    is scalar (seen: the law's loops holding the 25 rules written out, in a kernel of its own,
    10x slower)."""
    import numba

    def packed(kernel, *args):
        options = {k: v for k, v in kernel.targetoptions.items() if k not in ('cache', 'nopython')}
        fresh = numba.njit(cache=False, **options)(kernel.py_func)
        fresh(*args)
        asm = next(iter(fresh.inspect_asm().values()))
        ops = re.findall(r'^\s+(v\w+pd)\s+[^\n]*%[yz]mm', asm, re.M)
        return collections.Counter('vround' if op in ('vrndscalepd', 'vroundpd') else op
                                   for op in ops)

    PT, ST, W = np.ones((P_FIXED, 8)), np.zeros(S_FIXED * ml.LP), np.zeros(ml.W_ROWS * ml.LP)
    front = packed(ml.lanes_front, PT, ST, W, 8, *(np.zeros(8) for _ in range(6)))
    grades = packed(ml.lanes_grades, PT, ST, W, 8, np.zeros(8, np.int64))
    back = packed(ml.lanes_back, PT, ST, W, 8, 0.001)
    assert front['vminpd'] >= 2 and front['vmaxpd'] >= 2, f'the front is not vectorised: {front}'
    assert grades['vround'] >= 1, f'the grades are not vectorised: {grades}'
    assert back['vdivpd'] >= 4, f'the normalisation is not vectorised: {back}'
    assert back['vminpd'] >= 10 and back['vmaxpd'] >= 10, f'the adaptive law is scalar: {back}'
