"""The generic discrete state-space controller kernel (halfcar_controller.statespace)."""

import numpy as np
import pytest

from halfcar_controller.base import MEASUREMENT_SIZE
from halfcar_controller.statespace import (StateSpaceController, pack_statespace,
                                           statespace_step)
from halfcar_plant.rundata import Measurement

RNG = np.random.default_rng(4)


def _meas(m):
    return Measurement(m[0:2], m[2:4], m[4:6], m[6:8], m[8:10])


def _random_design(n):
    A = RNG.normal(0, 0.3, (n, n))
    if n:
        A *= 0.9 / np.abs(np.linalg.eigvals(A)).max()   # stable
    return (A, RNG.normal(0, 1, (n, MEASUREMENT_SIZE)), RNG.normal(0, 400, (2, n)),
            RNG.normal(0, 400, (2, MEASUREMENT_SIZE)), RNG.normal(0, 1e-3, (n, 2)))


def _reference(design, ms, limit):
    """The law of the module docstring, written out in numpy."""
    A, B, C, D, E = design
    x = np.zeros(A.shape[0])
    out = []
    for m in ms:
        u = np.clip(C @ x + D @ m, -limit, limit)
        x = A @ x + B @ m + E @ u
        out.append(u)
    return np.array(out)


@pytest.mark.parametrize('n', [0, 1, 6])
def test_kernel_equals_the_numpy_law_with_saturation(n):
    design = _random_design(n)
    ms = RNG.normal(0, 1, (400, MEASUREMENT_SIZE))
    ctrl = StateSpaceController(lambda dt: design, force_limit=900.0)
    got = np.array([ctrl.update(k * 1e-3, _meas(m), 1e-3) for k, m in enumerate(ms)])
    want = _reference(design, ms, 900.0)
    assert (np.abs(want) == 900.0).any() and (np.abs(want) < 900.0).any()   # both regimes
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def test_uncompiled_source_equals_the_compiled_kernel():
    design = _random_design(5)
    p = pack_statespace(*design, force_limit=2500.0)
    py = getattr(statespace_step, 'py_func', statespace_step)
    s1, s2 = np.zeros(3 + 10), np.zeros(3 + 10)
    u1, u2 = np.empty(2), np.empty(2)
    for m in RNG.normal(0, 1, (200, MEASUREMENT_SIZE)):
        statespace_step(p, s1, m, 1e-3, u1)
        py(p, s2, m, 1e-3, u2)
        np.testing.assert_allclose(u1, u2, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(s1, s2, rtol=1e-13, atol=1e-12)


def test_a_discrete_integrator_sums_its_input():
    """x <- x + dt y1, u = k x: after N samples of a constant y1 = v, u = k v dt N (closed form)."""
    k, v, dt, n = 2.0e4, 0.3, 1.0e-3, 50
    B = np.zeros((1, MEASUREMENT_SIZE))
    B[0, 2] = dt
    design = (np.eye(1), B, np.array([[k], [-k]]), np.zeros((2, MEASUREMENT_SIZE)),
              np.zeros((1, 2)))
    ctrl = StateSpaceController(lambda _: design)
    m = np.zeros(MEASUREMENT_SIZE)
    m[2] = v
    for i in range(n):
        u = ctrl.update(i * dt, _meas(m), dt)
    np.testing.assert_allclose(u, [k * v * dt * (n - 1), -k * v * dt * (n - 1)], rtol=1e-12)
    ctrl.reset()
    assert np.all(ctrl.update(0.0, _meas(m), dt) == 0.0)


def test_bad_shapes_are_one_line_naming_the_matrix():
    A, B, C, D, E = _random_design(3)
    with pytest.raises(ValueError, match=r'B has shape \(3, 9\), expected \(3, 10\)'):
        pack_statespace(A, B[:, :9], C, D, E, 2500.0)
    with pytest.raises(ValueError, match='D has non-finite entries'):
        pack_statespace(A, B, C, np.full_like(D, np.nan), E, 2500.0)
