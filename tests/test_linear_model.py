"""The linearised half-car (halfcar_controller.linear_model) against the nonlinear model.

The nonlinear model is odd in (x, w) (sin, cos theta and theta'^2 sin theta appear only
in odd combinations), so its Taylor series at rest has no second-order term: at a state
and input of size eps the linear model's residual is O(eps^3).  The tests check both the
size (relative residual below (2 eps)^2, the cubic term of sin/cos with a factor of
margin for the moment arms) and the order (halving eps divides the residual by ~8).
"""

import numpy as np
import pytest

from halfcar_controller import linear_model as lm
from halfcar_plant.model import (NOUTPUTS, NSTATES, VehicleParams, derivatives_into,
                                 outputs_into)

CARS = [VehicleParams(),
        VehicleParams(M=450.0, J=800.0, a=1.2, b=1.6, k=(1.2e4, 0.9e4), c=(900.0, 1300.0),
                      kt=(1.1e5, 0.9e5), mt=(27.0, 33.0))]


def _nonlinear(x, w, p):
    f = np.empty(NSTATES)
    o = np.empty(NOUTPUTS)
    derivatives_into(x, w, p.vector, f)
    outputs_into(x, w, p.vector, o)
    return np.concatenate([f, o])


def _linear(x, w, sys):
    return np.concatenate([sys.A @ x + sys.B @ w, sys.C @ x + sys.D @ w])


# a state and input of unit size in their own units (m, rad, m/s, rad/s, N scaled by 1e4)
_RNG = np.random.default_rng(18)
_X = _RNG.uniform(-1.0, 1.0, NSTATES)
_W = _RNG.uniform(-1.0, 1.0, 4) * np.array([1.0e4, 1.0e4, 1.0, 1.0])


@pytest.mark.parametrize('p', CARS, ids=['paper', 'asymmetric'])
def test_linear_model_equals_the_nonlinear_one_to_third_order(p):
    sys = lm.linear_halfcar(p)
    residual = {}
    for eps in (2.0e-2, 1.0e-2):
        x, w = eps * _X, eps * _W
        lin = _linear(x, w, sys)
        nl = _nonlinear(x, w, p)
        scale = np.abs(lin).max()
        residual[eps] = np.abs(nl - lin).max()
        assert residual[eps] < (2 * eps) ** 2 * scale, (eps, residual[eps] / scale)
    ratio = residual[2.0e-2] / residual[1.0e-2]
    assert 7.5 < ratio < 8.5, ratio   # third order: 2^3 = 8 (second order would give 4)


def test_rows_and_columns_are_named_as_the_plant_lays_them_out():
    assert lm.STATES[0] == 'zc' and len(lm.STATES) == NSTATES
    assert len(lm.OUTPUTS) == NOUTPUTS
    assert [lm.OUTPUTS[i] for i in lm.PERFORMANCE] == [
        'heave_acc', 'pitch_acc', 'deflection[front]', 'deflection[rear]',
        'tyre_load[front]', 'tyre_load[rear]']
    assert [lm.OUTPUTS[i] for i in lm.SENSORS][0] == 'corner_vel[front]'
    assert not any(lm.OUTPUTS[i].startswith(('corner_pos', 'tyre')) for i in lm.SENSORS)
    A, B, C, D = lm.linear_halfcar().select(lm.FORCE, lm.PERFORMANCE)
    assert B.shape == (8, 2) and C.shape == (6, 8) and D.shape == (6, 2)


def _quarter_car_hz(ms, mu, k, kt):
    """Undamped modes of a quarter car: ms mu w^4 - (k mu + (k + kt) ms) w^2 + k kt = 0."""
    w2 = np.roots([ms * mu, -(k * mu + (k + kt) * ms), k * kt])
    return np.sort(np.sqrt(w2)) / (2 * np.pi)


def test_modes_are_the_quarter_cars_of_heave_and_pitch():
    """Symmetric car (a = b): heave is the quarter car with body mass M / 2, pitch the one
    with J / (2 a^2); SPEC section 8's 0.98 Hz, 1.09 Hz and ~9.5 Hz come out of these."""
    p = VehicleParams(c=(0.0, 0.0))
    hz = np.sort(np.abs(np.linalg.eigvals(lm.linear_halfcar(p).A).imag)) / (2 * np.pi)
    heave = _quarter_car_hz(250.0, 30.0, 1.0e4, 1.0e5)
    pitch = _quarter_car_hz(910.0 / (2 * 1.5**2), 30.0, 1.0e4, 1.0e5)
    want = np.sort(np.repeat([heave[0], pitch[0], heave[1], pitch[1]], 2))
    np.testing.assert_allclose(hz, want, rtol=1e-9)
    assert 0.95 < heave[0] < 1.0 and 1.05 < pitch[0] < 1.1 and 9.0 < heave[1] < 10.5


@pytest.mark.parametrize('p', CARS, ids=['paper', 'asymmetric'])
def test_state_from_measurement_inverts_the_measurement_rows(p):
    sys = lm.linear_halfcar(p)
    T = lm.state_from_measurement(p)
    np.testing.assert_allclose(T @ sys.C[list(lm.MEASUREMENT)], np.eye(NSTATES), atol=1e-12)


def test_static_gains_are_those_of_the_springs():
    """A steady force pair and a level road offset h: the closed forms of statics."""
    p = CARS[1]
    sys = lm.linear_halfcar(p)
    h = 0.01
    x = np.linalg.solve(sys.A, -sys.B @ np.array([0.0, 0.0, h, h]))
    np.testing.assert_allclose(x[:4], [h, 0.0, h, h], atol=1e-12)   # the car rises with the road
    u = np.array([300.0, 300.0])
    x = np.linalg.solve(sys.A, -sys.B @ np.array([*u, 0.0, 0.0]))
    o = sys.C @ x + sys.D @ np.array([*u, 0.0, 0.0])
    # the actuator only pushes body and wheel apart: tyre loads unchanged, deflections u / k
    np.testing.assert_allclose(o[14:16], 0.0, atol=1e-9)
    np.testing.assert_allclose(o[8:10], u / np.asarray(p.k), rtol=1e-9)


def test_ss_is_the_selected_system_with_its_names():
    sys = lm.linear_halfcar()
    ss = sys.ss(lm.FORCE, lm.PERFORMANCE)
    A, B, C, D = sys.select(lm.FORCE, lm.PERFORMANCE)
    for got, want in zip((ss.A, ss.B, ss.C, ss.D), (A, B, C, D)):
        np.testing.assert_array_equal(np.asarray(got), want)
    assert ss.input_labels == ['u1', 'u2']
    assert ss.output_labels[0] == 'heave_acc' and ss.state_labels[1] == 'theta'
    # a level road lift of 1 m: the front corner rises 1 m, its tyre load does not change
    road = sys.ss(lm.ROAD, [2, 14])
    np.testing.assert_allclose(np.asarray(road.dcgain()) @ [1.0, 1.0], [1.0, 0.0], atol=1e-9)
