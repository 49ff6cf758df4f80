"""The fuzzy approximator of equations (20)-(22) and its adaptive law (31).

Two inputs ``x1`` (the integral of the error, eq. 17; MFAFLC feeds it washed
out, `mfaflc`) and ``x2`` (the error), five Gaussian membership functions
each, 25 rules ``R^(l1 l2)``: if ``x1`` is ``A1^l1`` and ``x2`` is ``A2^l2``
then ``f`` is ``B^(l1 l2)``, product inference, singleton consequents
``theta_(l1 l2)`` and the centre-average defuzzifier:

    f_hat(x | theta) = theta^T xi(x),
    xi_(l1 l2)(x) = mu_1^l1(x1) mu_2^l2(x2) / sum_(l1, l2) mu_1^l1(x1) mu_2^l2(x2)   (22)

Because the premise is a product, the denominator factorises,
``sum_(l1 l2) mu_1 mu_2 = (sum mu_1)(sum mu_2)``, so
``xi = (mu_1 / sum mu_1) outer (mu_2 / sum mu_2)``: the same numbers as (22),
computed with 10 exponentials instead of 25 products.

Shapes: inputs are (2,) or (2, N) ([front, rear] and an optional batch);
memberships are (5,) + input shape; the basis and `theta` are (5, 5) + input
shape, so each loop (and each vehicle of a batch) has its own 25 consequents.
"""

from __future__ import annotations

import math

import numpy as np

from halfcar_plant.jit import kernel

N_SETS = 5

CLAMP = 20.0
"""Inputs are clamped to 20 scaled units beyond the outer centres (see `FuzzyBasis.basis`)."""


@kernel
def normalized_grades(x, g, cg, lo, hi, out):
    """mu^l(x) / sum_l mu^l(x) of one input into `out` (5,).

    `g` = 1 / (sqrt2 sigma), `cg` the centres times g (5,), ``[lo, hi]`` the
    clamp of the scaled input ``x g``.
    """
    xs = min(max(x * g, lo), hi)
    total = 0.0
    for q in range(5):
        d = xs - cg[q]
        m = math.exp(-(d * d))
        out[q] = m
        total += m
    inv = 1.0 / total   # one division and five products (within an ulp of five divisions)
    for q in range(5):
        out[q] *= inv


def gaussian_sets(half_range: float, sigma_ratio: float = 0.5):
    """Centres and width of five evenly spaced Gaussian sets on ``[-half_range, half_range]``.

    Returns ``(centres (5,), sigma)``; ``sigma = sigma_ratio * spacing``.
    """
    centres = np.linspace(-half_range, half_range, N_SETS)
    return centres, sigma_ratio * (centres[1] - centres[0])


class FuzzyBasis:
    """Fuzzy basis vector xi(x) of eq. (22) for two inputs with five Gaussian sets each.

    Parameters
    ----------
    centres1, centres2 : array (5,)
        Centres of the sets of x1 and x2 (same unit as the input).
    sigma1, sigma2 : float
        Widths (standard deviations) of the Gaussians, same unit.
    """

    def __init__(self, centres1, sigma1, centres2, sigma2):
        c1 = np.asarray(centres1, dtype=float)
        c2 = np.asarray(centres2, dtype=float)
        if c1.shape != (N_SETS,) or c2.shape != (N_SETS,):
            raise ValueError('expected five centres per input')
        if sigma1 <= 0.0 or sigma2 <= 0.0:
            raise ValueError('Gaussian widths must be positive')
        # mu = exp(-0.5 ((x - c) / sigma)^2) = exp(-(x * g - c * g)^2) with g = 1/(sqrt(2) sigma)
        self._g1 = 1.0 / (np.sqrt(2.0) * sigma1)
        self._g2 = 1.0 / (np.sqrt(2.0) * sigma2)
        self._cg1 = c1 * self._g1
        self._cg2 = c2 * self._g2
        self.centres1, self.centres2 = c1, c2
        self.sigma1, self.sigma2 = float(sigma1), float(sigma2)

    def memberships(self, x1, x2):
        """Membership grades mu_1^l(x1), mu_2^l(x2), each of shape (5,) + input shape."""
        x1 = np.asarray(x1, dtype=float)
        x2 = np.asarray(x2, dtype=float)
        ex = (slice(None),) + (None,) * x1.ndim
        return (np.exp(-np.square(x1 * self._g1 - self._cg1[ex])),
                np.exp(-np.square(x2 * self._g2 - self._cg2[ex])))

    def basis(self, x1, x2) -> np.ndarray:
        """xi(x) of eq. (22), shape (5, 5) + input shape; it sums to one over the first two axes.

        In scaled units ((x - c) / (sqrt2 sigma)) an input further than 20 from
        the outer centres is moved to 20: its outer grade exp(-400) stays far
        above underflow and already outweighs its neighbour's by exp(-40) or
        less, so xi is unchanged to double precision and always sums to one.
        Each element goes through the kernel `normalized_grades`.
        """
        x1 = np.asarray(x1, dtype=float)
        x2 = np.broadcast_to(np.asarray(x2, dtype=float), x1.shape)
        a1, a2 = np.empty(N_SETS), np.empty(N_SETS)
        out = np.empty((N_SETS, N_SETS) + x1.shape)
        lo1, hi1, lo2, hi2 = self.bounds
        for idx in np.ndindex(x1.shape):
            normalized_grades(float(x1[idx]), self._g1, self._cg1, lo1, hi1, a1)
            normalized_grades(float(x2[idx]), self._g2, self._cg2, lo2, hi2, a2)
            out[(slice(None), slice(None)) + idx] = a1[:, None] * a2[None, :]
        return out

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Clamp bounds of the scaled inputs ``(lo1, hi1, lo2, hi2)``."""
        return (float(self._cg1.min() - CLAMP), float(self._cg1.max() + CLAMP),
                float(self._cg2.min() - CLAMP), float(self._cg2.max() + CLAMP))


def fuzzy_output(theta, xi):
    """f_hat = theta^T xi, eq. (21): sum over the 25 rules, shape = input shape."""
    return np.einsum('ij...,ij...->...', theta, xi)
