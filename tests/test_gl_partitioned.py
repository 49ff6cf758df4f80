"""The GL sum by partitioned FFT convolution against its definition (the direct sum)."""

import numpy as np
import pytest

from halfcar_controller.fractional import gl_weights
from halfcar_controller.gl_partitioned import (DIRECT_MAX, GL_BLOCK, bit_reversed, block_size,
                                               fft_forward, fft_inverse, param_size, partitions,
                                               pgl_prefill, pgl_push, plan, state_size,
                                               twiddles)

ORDERS = (0.35, 1.35)        # MFAFLC's pair: lambda - 1 and lambda
DT = 1e-3
CASES = [(L, B) for B in sorted({32, GL_BLOCK})
         for L in (1, 2, B - 1, B, B + 1, 2 * B, 2 * B + 1)] + [
    (L, None) for L in (5, DIRECT_MAX, DIRECT_MAX + 1, 1000)] + [(1000, 32)]
"""(window, block): every window around the block size with B = GL_BLOCK forced and with the
B = 32 of before, and the default choice (`block_size`: direct up to DIRECT_MAX, blocks
beyond)."""


def _wrev(window: int) -> np.ndarray:
    """Scaled weights oldest first: `fractional.ShortMemoryGL`'s layout."""
    return np.stack([gl_weights(q, window) * DT ** -q for q in ORDERS])[:, ::-1].copy()


def _run(window: int, x: np.ndarray, prefill: bool, block: int | None = None) -> np.ndarray:
    p = plan(_wrev(window), block)
    assert p.size == param_size(len(ORDERS), window, block)
    s = np.zeros(state_size(len(ORDERS), window, block))
    if prefill:
        pgl_prefill(p, s, x[0].copy(), len(ORDERS))
    out = np.empty(2 * len(ORDERS))
    got = np.empty((len(x), len(ORDERS), 2))
    for i, f in enumerate(x):
        pgl_push(p, s, f.copy(), out)
        got[i] = out.reshape(len(ORDERS), 2)
    return got


def _direct(window: int, x: np.ndarray, prefill: bool) -> tuple[np.ndarray, np.ndarray]:
    """The definition, D_k = sum_j w_j x_(k-j) over the last `window` samples (before t = 0:
    zero, or the first sample when prefilled), and sum_j |w_j x_(k-j)|, its condition."""
    w = _wrev(window)[:, ::-1]
    before = np.repeat(x[:1], window, axis=0) if prefill else np.zeros((window, 2))
    padded = np.concatenate([before, x])
    want = np.empty((len(x), len(ORDERS), 2))
    size = np.empty_like(want)
    for k in range(len(x)):
        hist = padded[k + window:k:-1]               # x_k, x_(k-1), ..., newest first
        want[k] = w @ hist
        size[k] = np.abs(w) @ np.abs(hist)
    return want, size


@pytest.mark.parametrize('window, block', CASES)
@pytest.mark.parametrize('prefill', [False, True])
def test_partitioned_sum_is_the_direct_sum(window, block, prefill):
    """Random-walk signals over many blocks, every window around the block size: the
    partitioned sum is the direct sum to rounding (1e-14 of sum |w_j x_(k-j)|; an
    off-by-one tap, block or partition gives errors of order 1)."""
    rng = np.random.default_rng(window)
    x = np.cumsum(rng.normal(size=(2 * window + 5 * GL_BLOCK + 7, 2)), axis=0)   # >= 2 windows
    got = _run(window, x, prefill, block)
    want, size = _direct(window, x, prefill)
    assert np.all(np.abs(got - want) <= 1e-14 * size), np.max(np.abs(got - want) / size)


def test_impulse_response_is_the_window_of_weights():
    """A unit impulse on the front signal only: the output is w_j for j < L, then zero (the
    window ends at L taps), and the rear stays zero (the packed complex signal separates)."""
    window = 3 * GL_BLOCK + 5
    x = np.zeros((window + 2 * GL_BLOCK, 2))
    x[0, 0] = 1.0
    got = _run(window, x, prefill=False, block=GL_BLOCK)
    w = _wrev(window)[:, ::-1]
    scale = np.abs(w).max()
    np.testing.assert_allclose(got[:window, :, 0], w.T, rtol=0, atol=1e-15 * scale)
    assert np.all(np.abs(got[window:, :, 0]) <= 1e-15 * scale)
    assert np.all(np.abs(got[:, :, 1]) <= 1e-15 * scale)


def test_prefilled_constant_gives_the_weights_sum():
    """History prefilled with c and c pushed: every step is c sum_j w_j (closed form), across
    several block boundaries."""
    window, c = 1000, np.array([0.3, -2.0])
    x = np.repeat(c[None, :], 3 * GL_BLOCK + 1, axis=0)
    got = _run(window, x, prefill=True)
    w = _wrev(window)
    want = w.sum(axis=1)[:, None] * c[None, :]
    size = np.abs(w).sum(axis=1)[:, None] * np.abs(c)[None, :]
    assert np.all(np.abs(got - want) <= 1e-14 * size)


@pytest.mark.parametrize('n', [4, 8, 64, 256])
def test_fft_pair_against_numpy(n):
    """fft_forward is numpy's FFT in bit-reversed order; fft_inverse undoes it (times n)."""
    rng = np.random.default_rng(n)
    z = rng.normal(size=n) + 1j * rng.normal(size=n)
    twr, twi = twiddles(n)
    re, im = z.real.copy(), z.imag.copy()
    fft_forward(re, im, twr, twi)
    np.testing.assert_allclose(re + 1j * im, np.fft.fft(z)[bit_reversed(n)], rtol=0,
                               atol=1e-14 * np.abs(z).sum())
    fft_inverse(re, im, twr, twi)
    np.testing.assert_allclose((re + 1j * im) / n, z, rtol=0, atol=1e-14 * np.abs(z).max())


def test_sizes_grow_with_the_window_by_partitions():
    """P = ceil((L - B) / B) partitions beyond the direct one; none up to L = B; short
    windows are one direct partition (B = L), long ones blocks of GL_BLOCK."""
    assert [partitions(L, GL_BLOCK) for L in (1, GL_BLOCK, GL_BLOCK + 1, 1000)] == [
        0, 0, 1, -(-(1000 - GL_BLOCK) // GL_BLOCK)]
    assert partitions(1000, 32) == 31 and partitions(1000, 64) == 15
    assert state_size(2, 1000) - state_size(2, 1000 - GL_BLOCK) == 4 * GL_BLOCK
    assert [block_size(L) for L in (1, DIRECT_MAX, DIRECT_MAX + 1)] == [1, DIRECT_MAX, GL_BLOCK]
    assert partitions(DIRECT_MAX) == 0
    with pytest.raises(ValueError, match='GL block 24: expected a power of two'):
        plan(_wrev(100), block=24)


@pytest.mark.parametrize('name', ['_spectrum_sums', 'fft_forward', 'fft_inverse'])
def test_the_block_kernels_are_vectorised(name):
    """The spectrum products and the FFTs' butterflies compiled afresh (numba shows no
    assembly of cached code), with the kernels' options: their products are packed.  Guards
    the contiguous slices they index (an offset added to the loop index is wrapped when
    negative, which turns the loads into gathers) and the sums' arrays declared apart."""
    import re

    import numba

    from halfcar_controller import gl_partitioned as gp
    from halfcar_plant import jit
    if not jit.COMPILED:
        pytest.skip('kernels run uncompiled')
    n, P, m = 64, 3, 2
    rng = np.random.default_rng(5)
    if name == '_spectrum_sums':
        jit.allow_noalias()
        fresh = numba.njit(noalias=True, error_model='numpy', boundscheck=False)(
            gp._spectrum_sums.py_func)
        fresh(rng.normal(size=2 * P * n), rng.normal(size=2 * m * P * n), np.zeros(m * n),
              np.zeros(m * n), P, n, 1)
    else:
        fresh = numba.njit(getattr(gp, name).py_func)
        fresh(rng.normal(size=n), rng.normal(size=n), *twiddles(n))
    asm = fresh.inspect_asm(fresh.signatures[0])
    packed = len(re.findall(r'\bvmulpd\s+[^\n]*%[yz]mm', asm))
    assert packed >= 4, f'{packed} packed products: {name} is not vectorised'
