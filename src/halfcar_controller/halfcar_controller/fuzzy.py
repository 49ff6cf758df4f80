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


EXP_LOW = -708.0
"""Least argument of `exp_neg`: its scale 2^n stays a normal number (n >= -1021)."""
_INV_LN2 = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
"""ln 2 to 32 bits (fdlibm's split): n ln2_hi is exact for |n| < 2^21."""
_LN2_LO = 1.90821492927058770002e-10
EXP_COEFFS = tuple(1.0 / math.factorial(k) for k in range(2, 14))
"""Taylor coefficients 1/2! ... 1/13! of (e^r - 1 - r) / r^2: on |r| <= ln2 / 2 the first term
left out, r^14/14!, is < 4.3e-18 (0.05 ulp of e^r)."""
_E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12, _E13 = EXP_COEFFS


@kernel(inline=True)
def exp_neg(x):
    """e^x for EXP_LOW <= x <= 0 (within 1 ulp of libm): x = n ln2 + r (Cody-Waite, |r| <=
    ln2/2, the rounding error of r carried to the last addition), e^r - 1 - r by its Taylor
    polynomial in Estrin's order (a short dependency chain), 1 + r split exactly into its
    rounded sum and error, the rest added to the error and the two summed last, times 2^n
    made from its bits.  No call and no branch, so a loop of it vectorises (`exp_into`)."""
    n = math.floor(x * _INV_LN2 + 0.5)
    t = x - n * _LN2_HI
    lo = n * _LN2_LO
    r = t - lo
    err = (t - r) - lo
    r2 = r * r
    r4 = r2 * r2
    b0 = (_E2 + _E3 * r) + (_E4 + _E5 * r) * r2
    b1 = (_E6 + _E7 * r) + (_E8 + _E9 * r) * r2
    b2 = (_E10 + _E11 * r) + (_E12 + _E13 * r) * r2
    q = b0 + r4 * (b1 + r4 * b2)
    h = 1.0 + r
    tail = ((1.0 - h) + r) + (r2 * q + err)   # 1 + r - h exactly (|1| >= |r|), then the rest
    return (h + tail) * np.int64((n + 1023) << 52).view(np.float64)


@kernel
def exp_grade(x):
    """e^x of a membership grade's argument: `exp_neg` on [EXP_LOW, 0], libm elsewhere (and
    for NaN); the one definition, so a grade has the same bits on every path."""
    if x >= EXP_LOW and x <= 0.0:
        return exp_neg(x)
    return math.exp(x)


@kernel(inline=True)
def exp_into(a, out):
    """``out[i] = exp_grade(a[i])`` over `a`, as one vector loop: `exp_neg` on every element
    (an argument outside its domain replaced by 0), then libm again for those outside."""
    outside = False
    for i in range(a.shape[0]):
        x = a[i]
        inside = (x >= EXP_LOW) & (x <= 0.0)
        outside |= not inside
        out[i] = exp_neg(x if inside else 0.0)
    if outside:
        for i in range(a.shape[0]):
            if not (a[i] >= EXP_LOW and a[i] <= 0.0):
                out[i] = math.exp(a[i])


@kernel(inline=True)
def grade_arguments(x, g, cg, lo, hi, a, at):
    """``a[at + q] = -(x g - cg[q])^2``, q < 5: the exponents of the five Gaussian grades of one
    input; `g` = 1 / (sqrt2 sigma), `cg` the centres times g, ``[lo, hi]`` the clamp of the
    scaled input ``x g``."""
    xs = min(max(x * g, lo), hi)
    for q in range(5):
        d = xs - cg[q]
        a[at + q] = -(d * d)


@kernel(inline=True)
def normalise_grades(m, at):
    """``m[at:at + 5] /= sum``: one division and five products (within an ulp of five
    divisions)."""
    total = 0.0
    for q in range(5):
        total += m[at + q]
    inv = 1.0 / total
    for q in range(5):
        m[at + q] *= inv


@kernel
def normalized_grades(x, g, cg, lo, hi, out):
    """mu^l(x) / sum_l mu^l(x) of one input into `out` (5,) (`grade_arguments`,
    `exp_grade`, `normalise_grades`: MFAFLC's kernel computes the same bits for its four
    inputs at once)."""
    grade_arguments(x, g, cg, lo, hi, out, 0)
    for q in range(5):
        out[q] = exp_grade(out[q])
    normalise_grades(out, 0)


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
