"""The half-car plant against closed forms, an independent integrator and the paper."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from halfcar_plant import parameters
from halfcar_plant.integrators import rk4_step
from halfcar_plant.model import (VehicleParams, derivatives, energy, linearised, outputs)
from halfcar_plant.parameters import PLANT_PARAMETERS, ParameterError, resolve
from halfcar_plant.plant import CommandGate, Plant

FLAT = np.zeros(2)


def free_decay(params, x0, seconds, dt=1e-3):
    plant = Plant(params, dt=dt, x0=x0)
    states = [plant.x]
    for _ in range(int(round(seconds / dt))):
        plant.step(np.zeros(2), FLAT)
        states.append(plant.x)
    return np.array(states)


def test_rk4_on_exponential_decay_is_fourth_order():
    def f(t, x, u, p):
        return -x

    errors = []
    for dt in (0.1, 0.05):
        x = np.array([1.0])
        for k in range(int(round(1.0 / dt))):
            x = rk4_step(f, k * dt, x, None, dt, None)
        errors.append(abs(x[0] - math.exp(-1.0)))
    assert errors[0] < 1e-5
    assert 14.0 < errors[0] / errors[1] < 18.0


def test_at_rest_on_flat_road_stays_at_rest():
    states = free_decay(VehicleParams(), np.zeros(8), 2.0)
    assert np.array_equal(states[-1], np.zeros(8))


def test_static_deflection_under_constant_force_is_F_over_k():
    # A constant actuator force at the front corner lifts the body; at equilibrium the
    # front spring carries it: deflection = F / k (eq. 2), the tyre is unloaded by 0.
    p = VehicleParams()
    plant = Plant(p)
    for _ in range(20000):
        plant.step(np.array([200.0, 0.0]), FLAT)
    out = plant.outputs(FLAT)
    assert out.deflection[0] == pytest.approx(200.0 / 1.0e4, rel=1e-4)
    assert out.deflection[1] == pytest.approx(0.0, abs=1e-7)
    assert abs(out.heave_acc) < 1e-6 and abs(out.pitch_acc) < 1e-6


def test_free_decay_loses_energy_monotonically():
    p = VehicleParams()
    x0 = np.array([0.05, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    states = free_decay(p, x0, 5.0)
    e = energy(states.T, np.zeros((4, len(states))), p)
    assert e[-1] < 0.01 * e[0]
    assert np.all(np.diff(e) <= 1e-12 * e[0])


def test_undamped_energy_is_conserved_to_integrator_accuracy():
    p = VehicleParams(c=(0.0, 0.0))
    x0 = np.array([0.05, 0.03, 0.01, -0.01, 0.1, -0.05, 0.2, 0.0])
    states = free_decay(p, x0, 10.0)
    e = energy(states.T, np.zeros((4, len(states))), p)
    drift = np.max(np.abs(e - e[0])) / e[0]
    assert drift < 1e-6
    # A 10x larger step must show a visibly larger drift (the check can fail).
    coarse = free_decay(p, x0, 10.0, dt=1e-2)
    e_coarse = energy(coarse.T, np.zeros((4, len(coarse))), p)
    assert np.max(np.abs(e_coarse - e_coarse[0])) / e_coarse[0] > 10 * drift


def test_linearised_matrices_match_the_jacobian_and_modal_frequencies():
    p = VehicleParams()
    Mm, C, K = linearised(p)
    A = np.block([[np.zeros((4, 4)), np.eye(4)],
                  [-np.linalg.solve(Mm, K), -np.linalg.solve(Mm, C)]])
    # Central-difference Jacobian of the nonlinear right-hand side at rest.
    J = np.zeros((8, 8))
    h = 1e-6
    for i in range(8):
        dx = np.zeros(8)
        dx[i] = h
        w = np.zeros(4)
        J[:, i] = (derivatives(0, dx, w, p) - derivatives(0, -dx, w, p)) / (2 * h)
    np.testing.assert_allclose(J, A, rtol=1e-6, atol=1e-6)
    lam = np.linalg.eigvals(A)
    freqs = np.sort(np.abs(lam[lam.imag > 0])) / (2 * np.pi)
    assert freqs[0] == pytest.approx(0.98, abs=0.01)   # heave
    assert freqs[1] == pytest.approx(1.09, abs=0.01)   # pitch
    assert freqs[2] == pytest.approx(9.5, abs=0.1)     # wheel hop
    assert freqs[3] == pytest.approx(9.5, abs=0.1)


def test_free_decay_oscillates_at_the_heave_frequency():
    # Independent of the matrices: count zero crossings of a heave-only release.
    p = VehicleParams()
    states = free_decay(p, np.array([0.05, 0, 0, 0, 0, 0, 0, 0]), 3.0)
    zc = states[:, 0]
    crossings = np.flatnonzero(np.diff(np.sign(zc)) != 0)
    period = 2 * np.mean(np.diff(crossings)) * 1e-3
    Mm, C, K = linearised(p)
    lam = np.linalg.eigvals(np.block([[np.zeros((4, 4)), np.eye(4)],
                                      [-np.linalg.solve(Mm, K), -np.linalg.solve(Mm, C)]]))
    damped = np.sort(lam.imag[lam.imag > 0])[0]
    assert 2 * np.pi / period == pytest.approx(damped, rel=0.03)


def test_rk4_agrees_with_solve_ivp():
    p = VehicleParams()

    def road(t):
        s = 15.0 * t
        return np.array([0.006 * math.sin(2 * math.pi * s / 15.0) if s >= 0 else 0.0,
                         0.006 * math.sin(2 * math.pi * (s - 3.0) / 15.0) if s >= 3.0 else 0.0])

    dt, n = 1e-3, 2000
    plant = Plant(p, dt=dt)
    xs = [plant.x]
    for k in range(n):
        plant.step(np.array([300.0, -200.0]), road(k * dt))
        xs.append(plant.x)
    xs = np.array(xs)

    # The same zero-order hold, integrated interval by interval with a tight tolerance.
    x = np.zeros(8)
    ref = [x]
    for k in range(n):
        w = np.concatenate([[300.0, -200.0], road(k * dt)])
        sol = solve_ivp(lambda t, y: derivatives(t, y, w, p), (k * dt, (k + 1) * dt), x,
                        method='DOP853', rtol=1e-12, atol=1e-14)
        x = sol.y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    scale = np.max(np.abs(ref), axis=0)
    # RK4's global error at 1 kHz for a 9.5 Hz wheel-hop mode is ~3e-7 of the signal.
    assert np.max(np.abs(xs - ref) / scale) < 1e-6


def test_rk4_error_on_the_half_car_falls_as_dt_to_the_fourth():
    p = VehicleParams()
    x0 = np.array([0.05, 0.02, 0.01, -0.01, 0.0, 0.0, 0.0, 0.0])
    sol = solve_ivp(lambda t, y: derivatives(t, y, np.zeros(4), p), (0.0, 1.0), x0,
                    method='DOP853', rtol=1e-13, atol=1e-15)
    errors = [np.max(np.abs(free_decay(p, x0, 1.0, dt)[-1] - sol.y[:, -1])) for dt in (2e-3, 1e-3)]
    assert 12.0 < errors[0] / errors[1] < 20.0


def test_nominal_passive_sine_road_matches_the_paper():
    # SPEC 8: the paper's passive 1.7193 is the steady-state peak pitch rate in deg/s.
    p = VehicleParams()
    plant = Plant(p)
    V, L = 15.0, 3.0

    def height(s):
        return 0.006 * math.sin(2 * math.pi * s / V) if s >= 0 else 0.0

    rate, pacc, hacc = [], [], []
    for k in range(10000):
        t = plant.t
        r = np.array([height(V * t), height(V * t - L)])
        out = plant.outputs(r)
        if t >= 5.0:
            rate.append(plant.x[5])
            pacc.append(out.pitch_acc)
            hacc.append(out.heave_acc)
        plant.step(np.zeros(2), r)
    assert np.degrees(np.max(np.abs(rate))) == pytest.approx(1.714, rel=0.01)
    assert np.max(np.abs(pacc)) == pytest.approx(0.188, rel=0.01)
    assert np.max(np.abs(hacc)) == pytest.approx(0.400, rel=0.01)


def test_outputs_are_consistent_with_the_state():
    p = VehicleParams()
    x = np.array([0.01, 0.02, 0.003, -0.002, 0.1, 0.2, -0.3, 0.4])
    w = np.array([100.0, -50.0, 0.004, 0.001])
    out = outputs(x, w, p)
    s = math.sin(0.02)
    assert out.corner_pos[0] == pytest.approx(0.01 + 1.5 * s)
    assert out.deflection[1] == pytest.approx(0.01 - 1.5 * s + 0.002)
    assert out.tyre_deflection[0] == pytest.approx(0.003 - 0.004)
    assert out.tyre_load[0] == pytest.approx(-1e5 * (0.003 - 0.004))
    # corner velocity/acceleration are the time derivatives of the corner heights
    h = 1e-7
    xp = x + h * derivatives(0, x, w, p)
    vel_fd = (outputs(xp, w, p).corner_pos - out.corner_pos) / h
    np.testing.assert_allclose(vel_fd, out.corner_vel, rtol=1e-5)
    acc_fd = (outputs(xp, w, p).corner_vel - out.corner_vel) / h
    np.testing.assert_allclose(acc_fd, out.corner_acc, rtol=1e-4)


def test_batched_plant_equals_single_runs():
    vehicles = [VehicleParams(M=450.0, mt=(27.0, 27.0)), VehicleParams(M=550.0, mt=(33.0, 33.0))]
    batch = Plant(VehicleParams.stack(vehicles), x0=np.zeros((8, 2)))
    singles = [Plant(v) for v in vehicles]
    for k in range(500):
        r = np.array([0.01 * math.sin(k * 1e-2), 0.0])
        u = np.array([100.0, -100.0])
        batch.step(np.stack([u, u], axis=-1), np.stack([r, r], axis=-1))
        for s in singles:
            s.step(u, r)
    for i, s in enumerate(singles):
        np.testing.assert_allclose(batch.x[:, i], s.x, rtol=1e-12, atol=1e-15)


def test_static_tyre_load_of_eq_9():
    p = VehicleParams(M=500.0, a=1.2, b=1.8, mt=(30.0, 27.0))
    np.testing.assert_allclose(p.static_tyre_load,
                               [9.8 * (1.8 * 500 / 3.0 + 30.0), 9.8 * (1.2 * 500 / 3.0 + 27.0)])


def test_plant_clamps_force_to_the_limit():
    a = Plant(VehicleParams())
    b = Plant(VehicleParams())
    a.step(np.array([1e6, -1e6]), FLAT)
    b.step(np.array([2500.0, -2500.0]), FLAT)
    assert np.array_equal(a.x, b.x)


def test_command_gate_rejects_non_finite_and_trips_the_watchdog():
    gate = CommandGate(force_limit=2500.0, timeout=0.02)
    assert gate.accept([100.0, 200.0], 0.0)
    assert not gate.accept([math.nan, 0.0], 0.001)
    assert not gate.accept([math.inf, 0.0], 0.001)
    assert gate.rejected == 2
    u, changed = gate.command(0.01)
    assert list(u) == [100.0, 200.0] and not changed
    u, changed = gate.command(0.0211)
    assert list(u) == [0.0, 0.0] and changed and gate.tripped
    u, changed = gate.command(0.03)
    assert not changed
    gate.accept([5e3, -5e3], 0.03)
    u, changed = gate.command(0.03)
    assert list(u) == [2500.0, -2500.0] and changed and not gate.tripped


@pytest.mark.parametrize('name, value', [
    ('sprung_mass', -500.0), ('sprung_mass', math.nan), ('unsprung_mass', [30.0]),
    ('suspension_stiffness', [1e4, math.inf]), ('mode', 'fast'), ('rate_hz', 1.5),
    ('deflection_limit', 0.0),
])
def test_bad_plant_parameters_name_the_parameter_value_and_range(name, value):
    with pytest.raises(ParameterError) as err:
        resolve(PLANT_PARAMETERS, {name: value}, node='plant_node')
    msg = str(err.value)
    assert f'plant_node.{name}' in msg and 'expected' in msg and '\n' not in msg


def test_unknown_plant_parameter_is_refused():
    with pytest.raises(ParameterError, match='plant_node.spring is not a parameter'):
        resolve(PLANT_PARAMETERS, {'spring': 1.0}, node='plant_node')


def test_from_parameters_is_from_values_of_the_resolved_values():
    overrides = {'sprung_mass': 480.0, 'unsprung_mass': [28.0, 32.0], 'rate_hz': 2000}
    values = resolve(PLANT_PARAMETERS, overrides, node='plant_node')
    for built in (VehicleParams.from_values(values), VehicleParams.from_parameters(overrides)):
        assert float(built.M) == 480.0 and list(built.mt) == [28.0, 32.0]
    np.testing.assert_array_equal(VehicleParams.from_values(values).vector,
                                  VehicleParams.from_parameters(overrides).vector)
    np.testing.assert_array_equal(
        VehicleParams.from_values(resolve(PLANT_PARAMETERS)).vector, VehicleParams().vector)


def test_from_values_takes_resolved_values_as_they_are():
    """No second `resolve`: a value the table would refuse is not looked at again."""
    values = {**resolve(PLANT_PARAMETERS), 'sprung_mass': 50.0}
    assert float(VehicleParams.from_values(values).M) == 50.0
    with pytest.raises(ParameterError, match='plant_node.sprung_mass'):
        VehicleParams.from_parameters({'sprung_mass': 50.0})


def test_the_parameter_tables_import_no_project_module():
    """parameters.py is the bottom layer: model and stability import it, never the reverse
    (not even inside a function)."""
    tree = ast.parse(Path(parameters.__file__).read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    project = ('halfcar_plant', 'halfcar_controller', 'halfcar_bags', 'halfcar_bringup',
               'road_profile')
    assert not {m for m in imported if m and m.split('.')[0] in project}
