"""Streaming pieces of the metrics: bounded state, fed one block of samples at a time.

* `BandDFT`: the Hann-windowed DFT of a record of known length n, only at
  the bins of a band, accumulated block by block with a chirp-z (Bluestein)
  transform: O(K) memory for K bins, whatever n.
* `SettlingTracker`: the last sample outside ``band * max|x|``, exactly,
  from a stack of the strict suffix maxima above the band.

The derivations are in docs/metrics.md ("Metrics from the run").
"""

from __future__ import annotations

import functools
import math

import numpy as np

from halfcar_plant.jit import kernel


# --------------------------------------------------------------------------- band DFT


def hann(j, n: int) -> np.ndarray:
    """Samples `j` of ``numpy.hanning(n)``, by its own formula (bit for bit)."""
    if n == 1:
        return np.ones(np.shape(j))
    k = 1 - n + 2 * np.asarray(j)
    return 0.5 + 0.5 * np.cos(np.pi * k / (n - 1))


def hann_dft(k, n: int) -> np.ndarray:
    """Sum over j < n of ``numpy.hanning(n)[j] exp(-2 pi i k j / n)`` for integer bins `k`.

    With ``w_j = 1/2 - cos(phi j)/2``, ``phi = 2 pi / (n - 1)``, the sum is three geometric
    series ``G(a) = sum_j exp(-i a j)`` at ``a = theta, theta -+ phi``, ``theta = 2 pi k / n``.
    ``G(theta) = 0`` unless n divides k (then n); with ``1 - exp(-i a) = 2 i sin(a/2)
    exp(-i a/2)`` and ``exp(-i (theta -+ phi) n) = exp(+-i phi)`` the other two give
    ``W = G(theta)/2 + sin(phi/2) exp(i theta/2) (1/sin(a/2) - 1/sin(b/2)) / 4`` with
    ``a, b = theta -+ phi``.  The half-angles are formed from exact integers
    (``a/2 = pi (k (n-1) - n) / (n (n-1))``), so nothing cancels near k = 1.
    """
    k = np.asarray(k, dtype=np.int64)
    if n <= 2:   # numpy.hanning: [1.0] and [0.0, 0.0]
        return np.full(k.shape, 1.0 if n == 1 else 0.0, complex)
    m = n * (n - 1)
    half_a = np.pi * (k * (n - 1) - n) / m
    half_b = np.pi * (k * (n - 1) + n) / m
    g0 = np.where(k % n == 0, float(n), 0.0)
    turn = np.exp(1j * np.pi * (k % (2 * n)) / n)
    return 0.5 * g0 + 0.25 * np.sin(np.pi / (n - 1)) * turn * (1 / np.sin(half_a)
                                                               - 1 / np.sin(half_b))


def band_bins(n: int, dt: float, f_lo: float, f_hi: float) -> np.ndarray:
    """Indices of the rfft bins of an n-sample record inside ``[f_lo, f_hi]`` (as `fft_peak`).

    The bin frequencies are ``k * (1 / (n dt))``, numpy's `rfftfreq` formula,
    evaluated on a small range of k only.
    """
    val = 1.0 / (n * dt)
    top = n // 2
    lo = min(max(int(math.floor(f_lo / val)) - 1, 0), top + 1)
    hi = min(max(int(math.ceil(f_hi / val)) + 1, 0), top)
    k = np.arange(lo, hi + 1)
    f = k * val
    return k[(f >= f_lo) & (f <= f_hi)]


def _phase(num, n: int) -> np.ndarray:
    """exp(-2 pi i num / n) for integer `num`, reduced modulo n first (exact phase)."""
    return np.exp(-2j * np.pi * (np.asarray(num, dtype=np.int64) % n) / n)


@functools.lru_cache(maxsize=32)
def _chirp_plan(n: int, K: int, B: int):
    """Constants of the chirp-z transform of B samples to K bins of an n-sample record.

    A pure function of its arguments (cached: a sweep builds many equal accumulators).
    """
    L = 1 << int(math.ceil(math.log2(B + K - 1)))
    r = np.arange(-(B - 1), K, dtype=np.int64)
    # c_r = exp(-pi i r^2 / n); r^2 mod 2n keeps the phase exact
    kern = np.zeros(L, complex)
    kern[:r.size] = np.conj(_chirp(r, n))
    plan = (L, _chirp(np.arange(B, dtype=np.int64), n), _chirp(np.arange(K, dtype=np.int64), n),
            np.fft.fft(kern), B - 1)
    for a in plan[1:4]:
        a.setflags(write=False)
    return plan


def _chirp(v, n: int) -> np.ndarray:
    return np.exp(-1j * np.pi * ((v * v) % (2 * n)) / n)


@kernel
def band_dft_add(S, x, w, anchor, step):
    """S[c, q] += sum_m x[c, m] w[m] p_q(m), and S[C, q] += sum_m w[m] p_q(m), per bin q.

    ``p_q(m) = anchor[q] step[q]^m`` by repeated multiplication from the exact
    phase of the chunk's first sample (`anchor`), so the phase error stays
    below a chunk's length times the rounding of one product.  `x` (C, B), `w` (B,).
    The bins are the inner loop: their recurrences are independent, so they
    overlap in the processor, and each bin's sums are the same operations in the
    same order as one bin at a time (the same bits).
    """
    C = x.shape[0]
    K = anchor.shape[0]
    acc = np.zeros((C + 1, K), dtype=np.complex128)
    p = anchor.copy()
    for m in range(w.shape[0]):
        wm = w[m]
        for c in range(C):
            xw = x[c, m] * wm
            for q in range(K):
                acc[c, q] += xw * p[q]
        for q in range(K):
            acc[C, q] += wm * p[q]
            p[q] = p[q] * step[q]
    for c in range(C + 1):
        for q in range(K):
            S[c, q] += acc[c, q]


class BandDFT:
    """Sum over j of ``x_j w_j exp(-2 pi i k j / n)`` for the band's bins k, block by block.

    `w` is ``numpy.hanning(n)``; the window's own band DFT W and the sums of
    w and of x are kept too, so that the mean-removed spectrum of `fft_peak`
    follows at the end: ``X_k - mean(x) W_k``.  `count` signals of the same
    record share the window and the transforms.
    """

    CHUNK = 1024
    """Samples are transformed in chunks aligned to multiples of CHUNK of the record, so
    the result does not depend on how the caller cuts the record into blocks."""

    DIRECT_BINS = 64
    """Up to this many bins the chunk's sums are direct (the compiled `band_dft_add`, about
    3 K complex products per sample); beyond, the chirp-z transform is cheaper."""

    def __init__(self, n: int, dt: float, band, count: int = 1):
        self.n = int(n)
        self.dt = float(dt)
        self.count = int(count)
        self.bins = band_bins(self.n, self.dt, *band) if self.n >= 2 else np.zeros(0, int)
        self.k0 = int(self.bins[0]) if self.bins.size else 0
        self.K = int(self.bins.size)
        self.S = np.zeros((self.count + 1, self.K), complex)   # X of each signal, then W
        if self.K > self.DIRECT_BINS:   # the chirp path: W in closed form, not summed
            self.S[-1] = hann_dft(self.bins, self.n)
        self._step = _phase(self.bins, self.n)
        self.wsum = 0.0
        self.xsum = np.zeros(self.count)
        self.j = 0
        self._pending = np.zeros((self.count, 0))

    def _plan(self, B: int):
        return _chirp_plan(self.n, self.K, B)

    def _zoom(self, y, j0: int) -> np.ndarray:
        """Sum over m of y_m exp(-2 pi i k (j0 + m) / n) for the K band bins, per row of y."""
        B = y.shape[1]
        L, cm, cq, fk, off = self._plan(B)
        m = np.arange(B, dtype=np.int64)
        pre = _phase(self.k0 * (j0 + m), self.n) * cm
        post = _phase(np.arange(self.K, dtype=np.int64) * j0, self.n) * cq
        out = np.empty((y.shape[0], self.K), complex)
        for r in range(y.shape[0]):   # row by row: a third of the temporaries at a time
            out[r] = post * np.fft.ifft(np.fft.fft(y[r] * pre, L) * fk)[off:off + self.K]
        return out

    def add(self, *xs) -> None:
        """The next samples of each of the `count` signals (equal lengths)."""
        x = np.concatenate([self._pending, np.asarray(xs, dtype=float).reshape(self.count, -1)],
                           axis=1)
        start = self.j - self._pending.shape[1]
        cut = start + x.shape[1]
        if cut < self.n:
            cut -= cut % self.CHUNK
        take = max(cut - start, 0)
        for a in range(0, take, self.CHUNK):
            self._transform(x[:, a:min(a + self.CHUNK, take)], start + a)
        self._pending = x[:, take:].copy()
        self.j = start + x.shape[1]

    def _transform(self, x, j0: int) -> None:
        w = hann(np.arange(j0, j0 + x.shape[1]), self.n)
        self.wsum += float(w.sum())
        self.xsum += x.sum(axis=1)
        if self.K > self.DIRECT_BINS:
            self.S[:-1] += self._zoom(x * w, j0)
        elif self.K:
            band_dft_add(self.S, np.ascontiguousarray(x), w, _phase(self.bins * j0, self.n),
                         self._step)

    def peak(self, i: int = 0) -> tuple[float, float]:
        """(frequency [Hz], amplitude) of signal `i`'s largest line, as `metrics.fft_peak`."""
        if self.n < 2 or self.K == 0 or self.j != self.n:
            return math.nan, math.nan
        amp = 2 * np.abs(self.S[i] - (self.xsum[i] / self.n) * self.S[-1]) / self.wsum
        q = int(np.argmax(amp))
        return float(self.bins[q] * (1.0 / (self.n * self.dt))), float(amp[q])


# --------------------------------------------------------------------------- settling


@kernel
def settle_push(sv, st, sn, size, x, t, floor):
    """Push |x_i| onto the stack of strict suffix maxima (values sv, times st, next times sn).

    Values not above `floor` (band times the running peak, never lower than
    the final threshold's share) are not kept.  The arrays must have room for
    every sample of `x`; returns the new size.
    """
    for i in range(x.shape[0]):
        v = abs(x[i])
        if size > 0 and math.isnan(sn[size - 1]):
            sn[size - 1] = t[i]
        while size > 0 and sv[size - 1] <= v:
            size -= 1
        if v > floor:
            sv[size] = v
            st[size] = t[i]
            sn[size] = math.nan
            size += 1
    while size > 0 and sv[size - 1] <= floor:
        size -= 1
    return size


class SettlingTracker:
    """`metrics.settling_time` of a signal fed block by block (bounded by its transient)."""

    def __init__(self, band: float):
        self.band = band
        self.peak = 0.0
        self.n = 0
        self.size = 0
        self.sv = np.zeros(256)
        self.st = np.zeros(256)
        self.sn = np.zeros(256)

    def add(self, t, x) -> None:
        x = np.ascontiguousarray(x, dtype=float)
        t = np.ascontiguousarray(t, dtype=float)
        if x.size == 0:
            return
        self.peak = max(self.peak, float(np.max(np.abs(x))))
        self.n += x.size
        need = self.size + x.size
        if need > self.sv.size:   # room for every sample of the block: one kernel call
            grow = max(2 * self.sv.size, need)
            self.sv, self.st, self.sn = (np.resize(a, grow) for a in (self.sv, self.st, self.sn))
        self.size = settle_push(self.sv, self.st, self.sn, self.size, x, t, self.band * self.peak)

    def result(self, t0: float) -> float:
        """Settling time after `t0` [s]: nan if not settled at the end, 0 if never out."""
        if self.n == 0:
            return math.nan
        thr = self.band * self.peak
        size = self.size
        while size > 0 and self.sv[size - 1] <= thr:
            size -= 1
        if size == 0:
            return 0.0
        nxt = self.sn[size - 1]
        return math.nan if math.isnan(nxt) else float(nxt - t0)
