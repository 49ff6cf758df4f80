"""Short-memory Grunwald-Letnikov fractional derivative with bounded memory.

The Grunwald-Letnikov (GL) derivative of order ``q`` of a sampled signal
``f_k = f(k h)`` is

    D^q f(t_k) ~= h^-q * sum_{j=0}^{L-1} w_j f_{k-j},
    w_0 = 1,  w_j = w_{j-1} (1 - (q + 1) / j),

where the weights ``w_j = (-1)^j binom(q, j)`` are computed once by the
recursion above.  Samples before ``t = 0`` are taken as zero (the lower
terminal of the derivative is t = 0).  The "short-memory principle"
(Podlubny 1999, section 7.3) keeps only the last ``L`` samples: memory and
cost per step are O(L), independent of how long the signal has run.  For a
signal bounded by ``M`` and ``0 < q < 1`` the truncation adds an error of at
most ``M (L h)^-q / |Gamma(1 - q)|``.

Several orders of the same signal share one history buffer (the sliding
surface (19) needs orders lambda - 1 and lambda of the same ``sig(e)^a``).
The signal may carry any shape, e.g. (2,) for [front, rear] or (2, N) for
a batch; the derivatives come back with a leading axis of one entry per order.
"""

from __future__ import annotations

from math import gamma

import numpy as np

from halfcar_plant.jit import kernel


def gl_weights(order: float, n: int) -> np.ndarray:
    """First `n` Grunwald-Letnikov weights ``(-1)^j binom(order, j)``, recursively.

    Returns a 1-D array of shape (n,); ``w[0] = 1``.
    """
    if n < 1:
        raise ValueError(f'n = {n!r}: expected at least one weight')
    j = np.arange(1, n, dtype=float)
    return np.concatenate([[1.0], np.cumprod(1.0 - (order + 1.0) / j)])


def short_memory_bound(order: float, bound: float, memory: float) -> float:
    """Podlubny's bound on the error of dropping the history older than `memory` [s].

    For ``|f| <= bound`` and ``0 < order < 1``: ``bound * memory^-order / |Gamma(1 - order)|``.
    """
    return bound * memory ** (-order) / abs(gamma(1.0 - order))


@kernel(reassociate=True, nrt=False)
def gl_push(wrev, buf, pos, f, out):
    """Write sample `f` (C,) into the doubled rings `buf` (C, 2L) at `pos`; derivatives into `out`.

    `wrev` (m, L) holds the scaled weights oldest first; ``out[o, c]`` is
    order o of column c, the dot product of ``wrev[o]`` with the last L samples
    of column c (contiguous in its ring).  Returns the next write position.
    Compiled, each dot product is vectorised (its additions reassociated into
    SIMD partial sums: about 3x faster at L = 1000; docs/kernels.md), so it
    differs from the sequential sum of the uncompiled reference in the last
    bits.
    """
    L = wrev.shape[1]
    C = f.shape[0]
    for c in range(C):
        buf[c, pos] = f[c]
        buf[c, pos + L] = f[c]
    for o in range(wrev.shape[0]):
        w = wrev[o]
        for c in range(C):
            x = buf[c, pos + 1:pos + 1 + L]
            acc = 0.0
            for j in range(L):
                acc += w[j] * x[j]
            out[o, c] = acc
    return pos + 1 if pos + 1 < L else 0


class ShortMemoryGL:
    """GL derivatives of one signal, of one or more orders, over a bounded window.

    Parameters
    ----------
    orders : float or sequence of float
        Derivative orders ``q`` (negative values are fractional integrals).
    dt : float
        Sample time h [s].
    window : int
        Number of samples kept, L >= 1 (memory = L * dt seconds).
    prefill : bool
        False (default): the signal is zero before the first sample (lower
        terminal t = 0, the textbook GL).  True: the history starts filled with
        the first sample, i.e. the signal is taken as constant before the
        controller started, so switching on at a nonzero error gives no
        ``h^-q`` kick.

    Notes
    -----
    The history is a doubled ring buffer per signal component, shape (C, 2 L)
    for C components: each sample is written at ``p`` and ``p + L`` so that the
    last L samples are always the contiguous slice ``[p + 1, p + L]`` (oldest
    first) and a dot product with the reversed weights gives each order, with
    no allocation that grows with time.
    """

    def __init__(self, orders, dt: float, window: int, prefill: bool = False):
        self.orders = np.atleast_1d(np.asarray(orders, dtype=float))
        self.dt = float(dt)
        self.window = int(window)
        if self.window < 1:
            raise ValueError(f'window = {window!r}: expected at least one sample')
        w = np.stack([gl_weights(q, self.window) * self.dt ** (-q) for q in self.orders])
        self._wrev = np.ascontiguousarray(w[:, ::-1])  # (m, L), oldest sample first
        self.prefill = bool(prefill)
        self._buf = None
        self._pos = 0

    def reset(self) -> None:
        """Forget the history (the signal is zero before the next sample)."""
        self._buf = None
        self._pos = 0

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the history buffer (constant once allocated)."""
        return 0 if self._buf is None else self._buf.nbytes

    def push(self, f) -> np.ndarray:
        """Append the sample `f` (at the current time) and return the derivatives.

        Returns an array of shape ``(len(orders),) + f.shape``.
        """
        f = np.asarray(f, dtype=float)
        L = self.window
        if self._buf is None:
            self._buf = np.zeros((f.size, 2 * L))
            if self.prefill:
                self._buf[:] = f.reshape(-1, 1)
            self._shape = (len(self.orders),) + f.shape
        out = np.empty((len(self.orders), f.size))
        self._pos = gl_push(self._wrev, self._buf, self._pos,
                            np.ascontiguousarray(f.reshape(-1)), out)
        return out.reshape(self._shape)
