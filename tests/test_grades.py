"""MFAFLC's Gaussian grades (`halfcar_controller.fuzzy`: `exp_neg`, `exp_grade`, `exp_into`;
docs/kernels.md, "MFAFLC's law"): the exponential against libm and long double, the vector
loop against the scalar definition, libm outside the domain, and the kernel's 20 grades
against `normalized_grades` of each input."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from halfcar_bringup.run.spec import RunSpec
from halfcar_controller import fuzzy
from halfcar_controller.mfaflc import S_WORK, mfaflc_step


def grade_arguments(points: int, seed: int = 1) -> np.ndarray:
    """Arguments over the whole domain [EXP_LOW, 0]: uniform, near 0 (where e^x is near 1
    and r is the whole argument), on and beside the multiples of ln 2 (the range
    reduction's boundaries), and the ends."""
    rng = np.random.default_rng(seed)
    n = np.arange(0, 1022)
    edges = np.concatenate([-(n + 0.5) * math.log(2.0), -n * math.log(2.0)])
    x = np.concatenate([rng.uniform(fuzzy.EXP_LOW, 0.0, points), -rng.exponential(0.5, points),
                        edges, np.nextafter(edges, 0.0), np.nextafter(edges, -np.inf),
                        [0.0, -0.0, -5e-324, -1e-300, fuzzy.EXP_LOW]])
    return x[(x >= fuzzy.EXP_LOW) & (x <= 0.0)]


def libm_exp(x: np.ndarray) -> np.ndarray:
    """libm's exp of each element (`math.exp`: numpy's own exp is not libm's on every numpy,
    1.26's AVX-512 loop differs from it by up to 2 ulp)."""
    return np.array([math.exp(v) for v in x])


def test_exp_within_an_ulp_of_libm_and_of_the_exact_value():
    """At most 1 ulp from libm and 0.75 ulp from the long double value (measured 0.69; libm's
    own 0.51 in the same units, the ulp of the double result), libm's bits on most arguments
    (measured 98.3 % of 606,134)."""
    x = grade_arguments(300_000)
    got = np.empty_like(x)
    fuzzy.exp_into(x, got)
    lib = libm_exp(x)
    ulp = np.spacing(lib)
    exact = np.exp(x.astype(np.longdouble))
    assert np.max(np.abs(got - lib) / ulp) <= 1.0
    assert float(np.max(np.abs((got.astype(np.longdouble) - exact) / ulp))) <= 0.75
    assert np.mean(got == lib) > 0.95


def test_the_vector_loop_is_the_scalar_definition_bit_for_bit():
    """`exp_into` over an array = `exp_grade` of each element, inside the domain and out of
    it (NaN, infinities, positive arguments and those below EXP_LOW are libm's)."""
    outside = [math.nan, -math.inf, math.inf, 1e-300, 0.5, 3.0, fuzzy.EXP_LOW - 1e-9, -745.0,
               -800.0]
    x = np.concatenate([grade_arguments(2_000, seed=2), outside])
    np.random.default_rng(3).shuffle(x)
    got = np.empty_like(x)
    fuzzy.exp_into(x, got)
    one = np.array([fuzzy.exp_grade(float(v)) for v in x])
    np.testing.assert_array_equal(got, one)
    np.testing.assert_array_equal([fuzzy.exp_grade(v) for v in outside], libm_exp(outside))


@pytest.mark.parametrize('n', [5, 20, 24, 33])
def test_exp_into_of_any_length(n):
    x = -np.linspace(0.0, 600.0, n)
    got = np.empty(n)
    fuzzy.exp_into(x, got)
    np.testing.assert_array_equal(got, [fuzzy.exp_grade(v) for v in x])


def test_mfaflc_grades_are_normalized_grades_of_each_input():
    """After an MFAFLC step its work area holds the 20 grades of its four inputs (front x1,
    x2, rear x1, x2), computed in one vector loop: each group of five is
    `normalized_grades` of its input, bit for bit."""
    _, _, ctrl = RunSpec.from_sources('mfaflc', 'random', 1.0).build()
    kind, p, s = ctrl.kernel_args(1e-3)
    s = s.copy()
    rng = np.random.default_rng(4)
    u = np.empty(2)
    lo1, hi1, lo2, hi2 = ctrl.fuzzy.bounds
    for k in range(200):
        m = rng.normal(scale=[0.05, 0.05, 0.5, 0.5, 5.0, 5.0, 0.02, 0.02, 0.3, 0.3])
        x1 = s[3:5].copy()   # the washed-out integral the step reads (it moves after)
        if k == 0:
            x1[:] = 0.0
        mfaflc_step(p, s, m, 1e-3, u)
        e = -m[2:4]
        gr = s[s.size - S_WORK + 34:s.size - S_WORK + 54]
        for i in range(2):
            a1, a2 = np.empty(5), np.empty(5)
            fuzzy.normalized_grades(x1[i], ctrl.fuzzy._g1, ctrl.fuzzy._cg1, lo1, hi1, a1)
            fuzzy.normalized_grades(e[i], ctrl.fuzzy._g2, ctrl.fuzzy._cg2, lo2, hi2, a2)
            np.testing.assert_array_equal(gr[10 * i:10 * i + 5], a1)
            np.testing.assert_array_equal(gr[10 * i + 5:10 * i + 10], a2)


def test_the_exponential_loop_is_vectorised():
    """`exp_into` compiled afresh (numba shows no assembly of cached code): its polynomial's
    products are packed (a call of libm in the loop, or a branch, would keep LLVM from it)."""
    import numba
    from halfcar_plant import jit
    if not jit.COMPILED:
        pytest.skip('kernels run uncompiled')
    x = np.linspace(-10.0, 0.0, 24)
    fresh = numba.njit(fuzzy.exp_into.py_func)
    fresh(x, np.empty_like(x))
    asm = fresh.inspect_asm(fresh.signatures[0])
    packed = len(re.findall(r'\bvmulpd\s+[^\n]*%[yz]mm', asm))
    assert packed >= 8, f'{packed} packed products: the exponential loop is not vectorised'
