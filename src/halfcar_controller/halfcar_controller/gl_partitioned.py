"""The short-memory GL sum of two signals by uniformly partitioned FFT convolution.

`fractional.gl_push` takes each derivative as one dot product of the L weights with the
last L samples: m orders x 2 signals x L multiply-adds a step (MFAFLC: 4,000 at L = 1000).
This is the same sum, the same L taps, split in partitions of B = `GL_BLOCK` taps:

* the newest B taps act directly on the newest B samples, every step;
* every older partition acts on whole past blocks of B samples, which are known once a
  block is complete: at each block boundary the contribution of all of them to the next
  B outputs is one FFT convolution (overlap-save, uniformly partitioned: the spectra of the
  last P input windows in a delay line, each multiplied by its partition's spectrum, one
  inverse FFT per order).

The two signals (MFAFLC's front and rear) travel as one complex signal, front + i rear:
the taps are real, so one complex FFT carries both and the inverse gives front and rear
as its real and imaginary parts.  Per step at L = 1000, B = 64, one order: ~610 flops
instead of 4,000, exact but for rounding (a different summation order from the direct sum: within
~1e-14 of the sum of |w_j x_j|; docs/kernels.md, "The fractional sum by blocks").
"""

from __future__ import annotations

import functools

import numpy as np

from halfcar_plant.jit import kernel

GL_BLOCK = 64
"""B for windows beyond `DIRECT_MAX`: taps of each partition, samples of each block (the FFTs
are of 2B points).  64 since MFAFLC sums one order: half the spectrum products and half the
bytes a step of B = 32, for twice the direct taps (docs/kernels.md)."""
DIRECT_MAX = 256
"""Windows up to this many taps are summed directly (one partition, B = L, no FFT): below
about 300 taps the direct dot product is the faster (docs/kernels.md)."""
_P_HEAD = 2
"""Parameters: [B, P], then the arrays (`param_size`).  B and P are read from the vector,
not compiled in: with a constant trip count LLVM unrolls the direct sum into slower code."""
_S_HEAD = 2
"""State: [position in the block, delay-line head], then the arrays (`state_size`)."""


def block_size(window: int) -> int:
    """B for a window of L taps: L itself up to `DIRECT_MAX`, else `GL_BLOCK`."""
    return window if window <= DIRECT_MAX else GL_BLOCK


def partitions(window: int, block: int | None = None) -> int:
    """P: the partitions beyond the direct one for a window of L taps (0 when L <= B)."""
    B = block or block_size(window)
    return max(0, -(-(window - B) // B))


def _offsets(B, P, m):
    """Where the arrays start, the one copy of both layouts: in the plan, H (re (m, P, 2B),
    then im) at `h` and the stages' twiddles (re (2B - 4), then im: `twiddles`) at `t`, after
    [B, P] and the direct
    taps (m, B); in the state, the older partitions' sums (m, 2, B) at `tl`, the delay line
    (re (P, 2B), then im) at `z` and the spectra summed (re (m, 2B), then im) at `acc`, after the
    two indices and the last two blocks (2, 2B).  Also each vector's length.  Plain Python
    for the sizes (no numba call at a controller's set-up); `_layout` is its compiled copy
    for the kernels."""
    N = 2 * B
    h = _P_HEAD + m * B
    t = h + 2 * m * P * N
    nt = N - 4 if P > 0 else 0   # no FFT without older partitions
    tl = _S_HEAD + 2 * N
    z = tl + 2 * m * B
    acc = z + 2 * P * N
    return h, t, t + 2 * nt, tl, z, acc, acc + 2 * m * N


_layout = kernel(_offsets)


def param_size(orders: int, window: int, block: int | None = None) -> int:
    """Length of `plan`'s vector: [B, P], direct taps (m, B), partition spectra (2, m, P,
    2B), twiddles (2, 2B - 4; none when P = 0)."""
    B = block or block_size(window)
    return _offsets(B, partitions(window, B), orders)[2]


def state_size(orders: int, window: int, block: int | None = None) -> int:
    """Length of the state: the two indices, the last two blocks (2, 2B), the current block's
    older-partition sums (m, 2, B), the delay line (2, P, 2B), the spectra summed (2, 2B)."""
    B = block or block_size(window)
    return _offsets(B, partitions(window, B), orders)[6]


def bit_reversed(n: int) -> np.ndarray:
    """The indices 0..n-1 (n = 2^k) in bit-reversed order."""
    bits = n.bit_length() - 1
    return np.array([int(format(i, f'0{bits}b')[::-1], 2) for i in range(n)])


def twiddles(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The twiddles ``exp(-2 pi i k / n)`` of each radix-2 stage of `fft_forward`, largest
    first (size n, n/2, ... 8: the first half of each, ``n - 4`` in all; none for n = 4), as
    (re, im): each stage's run contiguous, so its butterflies vectorise."""
    k = np.arange(n // 2)
    wr, wi = np.cos(2 * np.pi * k / n), -np.sin(2 * np.pi * k / n)
    idx = [np.arange(size // 2) * (n // size) for size in (n >> s for s in range(n.bit_length()))
           if size >= 8]
    idx = np.concatenate(idx) if idx else np.zeros(0, dtype=int)
    return wr[idx], wi[idx]


def plan(wrev: np.ndarray, block: int | None = None) -> np.ndarray:
    """The parameter vector of `pgl_push` for the scaled weights `wrev` (m, L), oldest first
    (`fractional.ShortMemoryGL`'s layout); `block` B (default `block_size`) must be a power
    of two when the window is longer.  A new array each call; the plans of the last few
    weights are kept (a study builds one MFAFLC per run, all with the same weights: ~0.3 ms
    each)."""
    wrev = np.ascontiguousarray(wrev, dtype=float)
    return _plan(wrev.tobytes(), wrev.shape, block).copy()


@functools.lru_cache(maxsize=8)
def _plan(data: bytes, shape: tuple, block: int | None) -> np.ndarray:
    wrev = np.frombuffer(data).reshape(shape)
    m, L = wrev.shape
    B = block or block_size(L)
    P, N = partitions(L, B), 2 * B
    if P and B & (B - 1):
        raise ValueError(f'GL block {B}: expected a power of two for a window of {L} taps')
    w = np.zeros((m, B * (P + 1)))
    w[:, :L] = wrev[:, ::-1]                        # w[o, j] multiplies x_(n-j)
    direct = w[:, B - 1::-1]                        # taps B-1 .. 0: oldest first
    spectra = np.fft.fft(w[:, B:].reshape(m, P, B), N, axis=2) / N   # 1/N of the inverse
    if P:
        spectra = spectra[:, :, bit_reversed(N)]   # the order `fft_forward` leaves
    twr, twi = twiddles(N) if P else (np.zeros(0), np.zeros(0))
    return np.concatenate([[B, P], direct.ravel(), spectra.real.ravel(), spectra.imag.ravel(),
                           twr, twi])


@kernel(inline=True)
def _halves(re, im, a0, half):
    """The two halves of the group at `a0` of a radix-2 stage, re and im: slices indexed by
    the loop's k (an offset added to k would be wrapped if negative: a gather)."""
    b = a0 + half
    return re[a0:b], re[b:b + half], im[a0:b], im[b:b + half]


@kernel(nrt=False)
def fft_forward(re, im, twr, twi):
    """Radix-2 decimation-in-frequency FFT of ``re + i im`` (length n = 2^k >= 4) in place:
    natural order in, bit-reversed order out, unscaled; `twr`, `twi` the stages' twiddles
    (`twiddles`).  Each stage's butterflies run over contiguous slices (they vectorise); the
    last two stages (twiddles 1 and -i) as one radix-4 pass without multiplications."""
    n = re.shape[0]
    size = n
    o = 0
    while size >= 8:
        half = size >> 1
        wr = twr[o:o + half]
        wi = twi[o:o + half]
        for a0 in range(0, n, size):
            ra, rb, ia, ib = _halves(re, im, a0, half)
            for k in range(half):
                ur = ra[k] - rb[k]
                ui = ia[k] - ib[k]
                ra[k] += rb[k]
                ia[k] += ib[k]
                rb[k] = ur * wr[k] - ui * wi[k]
                ib[k] = ur * wi[k] + ui * wr[k]
        o += half
        size >>= 1
    for a in range(0, n, 4):
        u0r = re[a] + re[a + 2]
        u0i = im[a] + im[a + 2]
        u2r = re[a] - re[a + 2]
        u2i = im[a] - im[a + 2]
        u1r = re[a + 1] + re[a + 3]
        u1i = im[a + 1] + im[a + 3]
        u3r = im[a + 1] - im[a + 3]            # (a1 - a3) (-i)
        u3i = re[a + 3] - re[a + 1]
        re[a] = u0r + u1r
        im[a] = u0i + u1i
        re[a + 1] = u0r - u1r
        im[a + 1] = u0i - u1i
        re[a + 2] = u2r + u3r
        im[a + 2] = u2i + u3i
        re[a + 3] = u2r - u3r
        im[a + 3] = u2i - u3i


@kernel(nrt=False)
def fft_inverse(re, im, twr, twi):
    """Radix-2 decimation-in-time inverse FFT in place, unscaled: bit-reversed order in
    (`fft_forward`'s), natural order out; the same twiddles, conjugated.  The first two
    stages (twiddles 1 and +i) as one radix-4 pass."""
    n = re.shape[0]
    for a in range(0, n, 4):
        v0r = re[a] + re[a + 1]
        v0i = im[a] + im[a + 1]
        v1r = re[a] - re[a + 1]
        v1i = im[a] - im[a + 1]
        v2r = re[a + 2] + re[a + 3]
        v2i = im[a + 2] + im[a + 3]
        tr = im[a + 3] - im[a + 2]             # (a2 - a3) (+i)
        ti = re[a + 2] - re[a + 3]
        re[a] = v0r + v2r
        im[a] = v0i + v2i
        re[a + 2] = v0r - v2r
        im[a + 2] = v0i - v2i
        re[a + 1] = v1r + tr
        im[a + 1] = v1i + ti
        re[a + 3] = v1r - tr
        im[a + 3] = v1i - ti
    size = 8
    while size <= n:
        half = size >> 1
        o = n - size   # the stage's twiddles: after those of the larger stages
        wr = twr[o:o + half]
        wi = twi[o:o + half]
        for a0 in range(0, n, size):
            ra, rb, ia, ib = _halves(re, im, a0, half)
            for k in range(half):
                tr = wr[k] * rb[k] + wi[k] * ib[k]   # the twiddle conjugated: -wi
                ti = wr[k] * ib[k] - wi[k] * rb[k]
                rb[k] = ra[k] - tr
                ib[k] = ia[k] - ti
                ra[k] += tr
                ia[k] += ti
        size <<= 1


@kernel(reassociate=True, nrt=False)
def _direct(p, s, r, out):
    """out[2 o + c] = the newest B taps on the newest B samples of signal c, plus the older
    partitions' share (SIMD partial sums: reassociated).  Flat slices only: numba's reshape
    is a call."""
    B = int(p[0])
    N = 2 * B
    m = out.shape[0] // 2
    tl = _layout(B, int(p[1]), m)[3]
    for o in range(m):
        w = p[_P_HEAD + o * B:_P_HEAD + (o + 1) * B]
        for c in range(2):
            x = s[_S_HEAD + c * N + r + 1:_S_HEAD + c * N + r + 1 + B]
            acc = 0.0
            for i in range(B):
                acc += w[i] * x[i]
            out[2 * o + c] = acc + s[tl + (2 * o + c) * B + r]


@kernel(vector=True, nrt=False)
def _spectrum_sums(z, h, acc_re, acc_im, P, N, head):
    """``acc[o] = sum_q Z[head + q] H[o, q]`` for every order o: `z` the delay line (re (P,
    N), then im), `h` the partition spectra (re (m, P, N), then im), the sums' real and
    imaginary parts (m, N) into `acc_re`, `acc_im`; flat.  A kernel of its own so that its
    arrays are declared apart (``vector``): the products vectorise over the bins without
    run-time overlap checks (LLVM gives up on a loop that needs more than eight).  Each
    window is read once for all orders; each bin's sum over q runs in the same order as a
    loop per order would."""
    m = acc_re.shape[0] // N
    for i in range(m * N):
        acc_re[i] = 0.0
        acc_im[i] = 0.0
    for q in range(P):
        src = head + q if head + q < P else head + q - P
        zr = z[src * N:(src + 1) * N]   # slices indexed by the loop's k: an offset added to k
        zi = z[(P + src) * N:(P + src + 1) * N]   # would be wrapped if negative, a gather
        for d in range(m):
            hr = h[(d * P + q) * N:(d * P + q + 1) * N]
            hi = h[((m + d) * P + q) * N:((m + d) * P + q + 1) * N]
            ar = acc_re[d * N:(d + 1) * N]
            ai = acc_im[d * N:(d + 1) * N]
            for k in range(N):
                ar[k] += zr[k] * hr[k] - zi[k] * hi[k]
                ai[k] += zr[k] * hi[k] + zi[k] * hr[k]


@kernel(nrt=False)
def _tails(p, s, m):
    """The older partitions' share of the next block's outputs, from the delay line whose
    newest window is at the head: ``tails[o] = IFFT(sum_q Z[head + q] H[o, q])``, last B
    (spectra in bit-reversed order)."""
    B, P = int(p[0]), int(p[1])
    N = 2 * B
    h, t, te, tl, z, acc, _ = _layout(B, P, m)
    nt = (te - t) // 2
    twr = p[t:t + nt]
    twi = p[t + nt:te]
    _spectrum_sums(s[z:z + 2 * P * N], p[h:h + 2 * m * P * N], s[acc:acc + m * N],
                   s[acc + m * N:acc + 2 * m * N], P, N, int(s[1]))
    for d in range(m):
        ar = s[acc + d * N:acc + (d + 1) * N]
        ai = s[acc + (m + d) * N:acc + (m + d + 1) * N]
        fft_inverse(ar, ai, twr, twi)
        for i in range(B):
            s[tl + 2 * d * B + i] = ar[B + i]
            s[tl + (2 * d + 1) * B + i] = ai[B + i]


@kernel(nrt=False)
def _window_spectrum(p, s, m, slot):
    """Delay-line entry `slot` = FFT of the last two blocks, front + i rear."""
    B, P = int(p[0]), int(p[1])
    N = 2 * B
    _, t, te, _, z, _, _ = _layout(B, P, m)
    nt = (te - t) // 2
    zr = s[z + slot * N:z + (slot + 1) * N]
    zi = s[z + (P + slot) * N:z + (P + slot + 1) * N]
    for k in range(N):
        zr[k] = s[_S_HEAD + k]
        zi[k] = s[_S_HEAD + N + k]
    fft_forward(zr, zi, p[t:t + nt], p[t + nt:te])


@kernel(nrt=False)
def pgl_prefill(p, s, f, m):
    """Start the history of `pgl_push` (m orders) as if the signal had always been `f` (2,)."""
    B, P = int(p[0]), int(p[1])
    N = 2 * B
    for k in range(N):
        s[_S_HEAD + k] = f[0]
        s[_S_HEAD + N + k] = f[1]
    s[0] = 0.0
    s[1] = 0.0
    if P > 0:
        _window_spectrum(p, s, m, 0)
        z = _layout(B, P, m)[4]
        for q in range(1, P):
            for k in range(N):
                s[z + q * N + k] = s[z + k]
                s[z + (P + q) * N + k] = s[z + P * N + k]
        _tails(p, s, m)


@kernel(nrt=False)
def pgl_push(p, s, f, out):
    """Push sample `f` (2,) and write its derivatives, order o of signal c at ``out[2 o + c]``
    (2 m,: flat, since numba's reshape is a call): the GL sum of the weights `plan` was
    given, the state `s` (`state_size`; zero: the signal was zero before, `pgl_prefill`: it
    was constant)."""
    m = out.shape[0] // 2
    B, P = int(p[0]), int(p[1])
    N = 2 * B
    r = int(s[0])
    s[_S_HEAD + B + r] = f[0]
    s[_S_HEAD + N + B + r] = f[1]
    _direct(p, s, r, out)
    r += 1
    if r == B:   # a block is complete: its window into the delay line, the next tails
        if P > 0:
            head = int(s[1]) - 1
            s[1] = head if head >= 0 else P - 1
            _window_spectrum(p, s, m, int(s[1]))
            _tails(p, s, m)
        for k in range(B):
            s[_S_HEAD + k] = s[_S_HEAD + B + k]
            s[_S_HEAD + N + k] = s[_S_HEAD + N + B + k]
        r = 0
    s[0] = r
