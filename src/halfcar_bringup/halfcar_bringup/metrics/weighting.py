"""The ISO 2631-1 Wk (and We) weighting as a causal IIR filter, fed one block at a time.

`wk_sos` designs it (four biquads, three for We, bilinear transform prewarped at each
section's corner); `WkFilter` runs it over consecutive blocks with a state of eight (six)
numbers, `sos_filter_into` one filter (the metrics run both in their one pass,
`window_pass`).  The derivations are in docs/metrics.md ("Metrics from
the run").
"""

from __future__ import annotations

import functools
import math

import numpy as np

from halfcar_plant.jit import kernel


def _bilinear(b, a, fw: float, dt: float):
    """Digital biquad of the analog ``(b2 s^2 + b1 s + b0) / (a2 s^2 + a1 s + a0)``.

    Bilinear transform prewarped at `fw` [Hz]; returns (b0, b1, b2, 1, a1, a2).
    """
    w = 2.0 * math.pi * fw
    c = w / math.tan(w * dt / 2.0)
    b2, b1, b0 = b
    a2, a1, a0 = a
    nb = (b2 * c * c + b1 * c + b0, 2.0 * (b0 - b2 * c * c), b2 * c * c - b1 * c + b0)
    na = (a2 * c * c + a1 * c + a0, 2.0 * (a0 - a2 * c * c), a2 * c * c - a1 * c + a0)
    return [nb[0] / na[0], nb[1] / na[0], nb[2] / na[0], 1.0, na[1] / na[0], na[2] / na[0]]


def wk_sos(dt: float, params: dict) -> np.ndarray:
    """Second-order sections (S, 6) of an ISO 2631-1 weighting at sample time `dt` [s].

    The factors of `metrics.weighting_response` (``Hh``, ``Hl``, ``Ht``, and
    ``Hs`` when `params` has ``f5``), each transformed alone; `params` as
    `metrics.WK_PARAMS` (4 sections) or `metrics.WE_PARAMS` (3).
    """
    w = {k: 2.0 * math.pi * params[k] for k in ('f1', 'f2', 'f3', 'f4', 'f5', 'f6')
         if k in params}
    s2 = math.sqrt(2.0)
    sections = [
        # Hh = s^2 / (s^2 + sqrt2 w1 s + w1^2)
        ((1.0, 0.0, 0.0), (1.0, s2 * w['f1'], w['f1'] ** 2), params['f1']),
        # Hl = w2^2 / (s^2 + sqrt2 w2 s + w2^2)
        ((0.0, 0.0, w['f2'] ** 2), (1.0, s2 * w['f2'], w['f2'] ** 2), params['f2']),
        # Ht = (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)
        ((0.0, 1.0 / w['f3'], 1.0), (1.0 / w['f4'] ** 2, 1.0 / (params['q4'] * w['f4']), 1.0),
         params['f4']),
    ]
    if 'f5' in w:   # We has no upward step (f5 = f6 = infinity)
        # Hs = (w5/w6)^2 (1 + s/(Q5 w5) + (s/w5)^2) / (1 + s/(Q6 w6) + (s/w6)^2)
        sections.append((tuple((w['f5'] / w['f6']) ** 2 * v for v in
                               (1.0 / w['f5'] ** 2, 1.0 / (params['q5'] * w['f5']), 1.0)),
                         (1.0 / w['f6'] ** 2, 1.0 / (params['q6'] * w['f6']), 1.0),
                         params['f6']))
    sos = np.array([_bilinear(b, a, fw, dt) for b, a, fw in sections])
    sos[0, :3] *= params['k']
    return sos


@kernel(nogil=True)
def sos_filter_into(sos, zi, x, out):
    """Filter `x` through `sos` (direct form II transposed) into `out`; state `zi` (S, 2)
    is advanced in place, so consecutive blocks make one record."""
    for i in range(x.shape[0]):
        v = x[i]
        for s in range(sos.shape[0]):
            y = sos[s, 0] * v + zi[s, 0]
            zi[s, 0] = sos[s, 1] * v - sos[s, 4] * y + zi[s, 1]
            zi[s, 1] = sos[s, 2] * v - sos[s, 5] * y
            v = y
        out[i] = v


class WkFilter:
    """A weighting filter (Wk, or We by its `params`) over consecutive blocks of one
    signal (zero initial state)."""

    def __init__(self, dt: float, params: dict):
        self.sos = _cached_sos(float(dt), tuple(params.items())).copy()
        self.zi = np.zeros((len(self.sos), 2))

    def filter(self, x) -> np.ndarray:
        """The weighted samples of the next block `x`."""
        x = np.ascontiguousarray(x, dtype=float)
        y = np.empty_like(x)
        sos_filter_into(self.sos, self.zi, x, y)
        return y


@functools.lru_cache(maxsize=16)
def _cached_sos(dt: float, params: tuple) -> np.ndarray:
    """`wk_sos` by value (a sweep builds two filters per run, all alike)."""
    return wk_sos(dt, dict(params))


def wk_filtered(x, dt: float, params: dict) -> np.ndarray:
    """`x` through the weighting's IIR filter (`params`: Wk or We) from rest: the weighted
    time signal of the metrics."""
    x = np.ascontiguousarray(x, dtype=float)
    sos = wk_sos(dt, params)
    out = np.empty_like(x)
    sos_filter_into(sos, np.zeros((len(sos), 2)), x, out)
    return out
