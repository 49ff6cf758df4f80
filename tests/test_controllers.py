"""Unit tests of the controller cores against known answers (no plant, no ROS)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from halfcar_controller import registry
from halfcar_plant.rundata import Measurement
from halfcar_controller.eso import LinearESO, expm_small
from halfcar_controller.fractional import ShortMemoryGL, gl_weights, short_memory_bound
from halfcar_controller.fuzzy import FuzzyBasis, fuzzy_output, gaussian_sets
from halfcar_controller.ipid import IPIDController
from halfcar_controller.mfaflc import MFAFLCController
from halfcar_controller.pid import PIDController, TravelReference

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'src' / 'halfcar_bringup' / 'config' / 'controllers.yaml'


def meas(y, acc=None, defl=None, defl_rate=None):
    """A Measurement carrying corner velocities `y` (other fields zero unless given)."""
    y = np.asarray(y, dtype=float)
    z = np.zeros_like(y)
    return Measurement(z, y, z if acc is None else np.asarray(acc, float),
                       z if defl is None else np.asarray(defl, float),
                       z if defl_rate is None else np.asarray(defl_rate, float))


# --------------------------------------------------------------------- fuzzy system (20)-(22)

def _basis():
    c1, s1 = gaussian_sets(0.01, 0.5)
    c2, s2 = gaussian_sets(0.05, 0.5)
    return FuzzyBasis(c1, s1, c2, s2)


def test_fuzzy_basis_sums_to_one_and_has_shape():
    fb = _basis()
    rng = np.random.default_rng(0)
    x1 = rng.normal(0.0, 0.02, (2, 7))
    x2 = rng.normal(0.0, 0.1, (2, 7))
    xi = fb.basis(x1, x2)
    assert xi.shape == (5, 5, 2, 7)
    assert np.all(xi >= 0.0)
    np.testing.assert_allclose(xi.sum(axis=(0, 1)), 1.0, rtol=0, atol=1e-12)
    # far outside the universe the grades would all underflow; xi still sums to one
    far = fb.basis(np.array([1e3, -1e3]), np.array([-1e4, 1e4]))
    np.testing.assert_allclose(far.sum(axis=(0, 1)), 1.0, atol=1e-12)
    assert far[4, 0, 0] == pytest.approx(1.0) and far[0, 4, 1] == pytest.approx(1.0)


def test_fuzzy_basis_matches_equation_22():
    fb = _basis()
    x1, x2 = np.array([0.004, -0.013]), np.array([-0.021, 0.07])
    m1, m2 = fb.memberships(x1, x2)
    for c in range(2):
        prod = np.array([[m1[i, c] * m2[j, c] for j in range(5)] for i in range(5)])
        expected = prod / prod.sum()            # (22), all 25 products written out
        np.testing.assert_allclose(fb.basis(x1, x2)[:, :, c], expected, rtol=1e-12)
    # Gaussian grades of (22): mu = exp(-(x - c)^2 / (2 sigma^2)), peak 1 at the centre
    assert m1[2, 0] == pytest.approx(math.exp(-0.004 ** 2 / (2 * fb.sigma1 ** 2)))
    assert fb.memberships(np.array([fb.centres1[1]]), np.array([0.0]))[0][1, 0] == 1.0


def test_fuzzy_output_is_centre_average_of_equation_20():
    fb = _basis()
    rng = np.random.default_rng(1)
    theta = rng.normal(size=(5, 5, 2))
    x1, x2 = np.array([0.002, 0.03]), np.array([0.01, -0.2])
    m1, m2 = fb.memberships(x1, x2)
    for c in range(2):
        w = m1[:, None, c] * m2[None, :, c]
        expected = (theta[:, :, c] * w).sum() / w.sum()
        assert fuzzy_output(theta, fb.basis(x1, x2))[c] == pytest.approx(expected, rel=1e-12)


# --------------------------------------------------------------------- Grunwald-Letnikov

def _gl_at_one(order, f, dt):
    n = int(round(1.0 / dt))
    gl = ShortMemoryGL(order, dt, n + 1)        # window covers the whole history
    for k in range(n + 1):
        d = gl.push(f(k * dt))
    return float(d[0])


@pytest.mark.parametrize('f, exact', [
    (lambda t: t, 2.0 * math.sqrt(1.0 / math.pi)),                      # D^0.5 t = 2 sqrt(t/pi)
    (lambda t: t * t, math.gamma(3.0) / math.gamma(2.5)),   # D^0.5 t^2 = G(3)/G(2.5) t^1.5
])
def test_gl_half_derivative_matches_closed_form_to_first_order(f, exact):
    e1 = _gl_at_one(0.5, f, 1e-2) - exact
    e2 = _gl_at_one(0.5, f, 1e-3) - exact
    # GL is first order: |error| <= h here, and dividing h by 10 divides the error by ~10
    assert abs(e1) < 1e-2 and abs(e2) < 1e-3
    assert 9.0 < e1 / e2 < 11.0


def test_gl_integer_orders_and_weights():
    w = gl_weights(0.5, 5)
    np.testing.assert_allclose(w, [1.0, -0.5, -0.125, -0.0625, -0.0390625])
    np.testing.assert_allclose(gl_weights(1.0, 4), [1.0, -1.0, 0.0, 0.0])
    gl = ShortMemoryGL((1.0, -1.0), 0.1, 50)     # order 1 = backward difference, -1 = sum
    for k in range(10):
        d = gl.push(np.array([k * 0.1, 2.0]))
    np.testing.assert_allclose(d[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(d[1, 1], 2.0 * 10 * 0.1)


def test_short_memory_is_bounded_and_within_its_error_bound():
    dt, window = 1e-3, 200
    gl = ShortMemoryGL(0.5, dt, window)
    full = ShortMemoryGL(0.5, dt, 5001)
    f = np.array([1.0, -1.0])                   # |f| <= 1
    gl.push(f)
    size = gl.memory_bytes
    for _ in range(5000):
        d_short = gl.push(f)
        d_full = full.push(f)
    assert gl.memory_bytes == size == 2 * window * f.nbytes   # no growth with time
    bound = short_memory_bound(0.5, 1.0, window * dt)
    assert np.all(np.abs(d_short - d_full)[0] <= bound)
    assert np.abs(d_short - d_full)[0, 0] > 0.1 * bound  # the bound is not vacuous


def test_gl_batched_equals_columns():
    dt = 1e-3
    a, b = ShortMemoryGL((0.3, 1.3), dt, 50), ShortMemoryGL((0.3, 1.3), dt, 50)
    rng = np.random.default_rng(2)
    for _ in range(120):
        x = rng.normal(size=(2, 3))
        da, db = a.push(x), b.push(x[:, 1])
    np.testing.assert_allclose(da[:, :, 1], db, rtol=1e-12)


# --------------------------------------------------------------------- ESO

def test_expm_small_matches_series_of_a_rotation():
    a = np.array([[0.0, -3.0], [3.0, 0.0]])
    np.testing.assert_allclose(expm_small(a), [[math.cos(3), -math.sin(3)],
                                               [math.sin(3), math.cos(3)]], atol=1e-12)


def test_eso_tracks_known_F_on_the_ultra_local_model():
    """y' = F(t) + alpha u: the ESO estimate follows F."""
    alpha, w0, dt = 0.1, 200.0, 1e-3
    eso = LinearESO(alpha, w0, dt)
    F = lambda t: 2.0 + np.array([np.sin(3 * t), -1.5])     # noqa: E731
    Fint = lambda t0, t1: (np.array([2.0 * (t1 - t0) - (np.cos(3 * t1) - np.cos(3 * t0)) / 3,  # noqa: E731
                                     0.5 * (t1 - t0)]))
    y = np.zeros(2)
    u = np.zeros(2)
    errs = []
    for k in range(3000):
        t = k * dt
        F_hat = eso.update(y, u)
        if t > 0.2:
            errs.append(np.abs(F_hat - F(t)))
        u = 5.0 * np.array([np.sin(t), np.cos(2 * t)])
        y = y + Fint(t, t + dt) + alpha * u * dt     # exact integration of the plant, u held
    errs = np.array(errs)
    # constant F (rear): exact after the transient; varying F: the lag 2 F'/w0 = 0.03
    assert errs[:, 1].max() < 1e-6
    assert errs[:, 0].max() < 2 * 3.0 / w0 + 0.005


# --------------------------------------------------------------------- PID

def test_pid_on_a_first_order_plant_matches_its_closed_form():
    """y' = b u + d, u = (kp e + ki int e)/alpha, e = -y: x = int y obeys x'' + kp x' + ki x = d."""
    kp, ki, alpha, dt = 18.1409, 18.1413, 0.1, 1e-4
    b, d, y0 = alpha, 0.5, 0.2
    pid = PIDController(kp, ki, 0.0, alpha, force_limit=1e9)
    r1, r2 = np.roots([1.0, kp, ki])
    # x = A e^{r1 t} + B e^{r2 t} + d/ki, x(0) = 0, x'(0) = y0
    A, B = np.linalg.solve([[1.0, 1.0], [r1, r2]], [-d / ki, y0])
    y = np.full(2, y0)
    worst = 0.0
    for k in range(20000):
        t = k * dt
        exact = A * r1 * math.exp(r1 * t) + B * r2 * math.exp(r2 * t)
        worst = max(worst, float(np.abs(y - exact).max()))
        u = pid.update(t, meas(y), dt)
        y = y + (b * u + d) * dt
    assert worst < 2e-3 * y0


def test_saturation_and_clamping_anti_windup():
    lim = 100.0
    pid = PIDController(1.0, 50.0, 0.0, 0.1, force_limit=lim)
    y = np.array([1.0, -1.0])                    # a large error for 1 s: demand >> limit
    for k in range(1000):
        u = pid.update(k * 1e-3, meas(y), 1e-3)
        assert np.all(np.abs(u) <= lim)
    # clamping stops the integral on the step that would cross the limit: the
    # demand rests just inside it, the integral does not wind up
    assert np.all(np.abs(u) >= 0.99 * lim) and u[0] < 0.0 < u[1]
    assert np.all(np.abs(pid.integral) <= lim * 0.1 / 50.0 + 1e-3)
    u = pid.update(1.0, meas(-0.01 * y), 1e-3)   # error reverses: u leaves the limit at once
    assert np.all(np.abs(u) < lim)


def test_travel_reference_acts_only_beyond_start():
    tr = TravelReference(0.06, 20.0)
    r, dr = tr(meas([0.0, 0.0], defl=[0.05, -0.08], defl_rate=[1.0, 2.0]))
    np.testing.assert_allclose(r, [0.0, -20.0 * (-0.02)])
    np.testing.assert_allclose(dr, [0.0, -40.0])


# --------------------------------------------------------------------- iPID, MFAFLC, toy plants

def _toy_loop(ctrl, steps=4000, dt=1e-3, b=0.004, limit=None, N=None, wobble=0.3):
    """y' = F(y, t) + b u, an unknown first-order plant; b = 0.004 ~ the car's corners."""
    shape = (2,) if N is None else (2, N)
    y = np.full(shape, 0.3)
    y[1] = -0.2
    trace = []
    for k in range(steps):
        t = k * dt
        u = ctrl.update(t, meas(y), dt)
        if limit is not None:
            assert np.all(np.abs(u) <= limit)
        F = -2.0 * y + 0.5 + wobble * np.sin(2.0 * t)
        y = y + (F + b * u) * dt
        trace.append((y.copy(), np.array(u, copy=True), None if ctrl.__dict__.get('s') is None
                      else np.array(ctrl.s, copy=True)))
    return trace


def _mfaflc(**kw):
    p = dict(alpha=0.1, eso_bandwidth=300.0, lam=1.5, k=0.35, a=1.0,
             eta1=3.0, eta2=0.01, phi=0.01, gamma=0.0, theta_max=50.0, e_mod=0.0,
             int_range=0.01, err_range=0.05, sigma_ratio=0.5, memory=1.0, force_limit=1e6)
    p.update(kw)
    return MFAFLCController(**p)


def test_ipi_imposes_the_error_dynamics_of_eq_13():
    """Exact ultra-local model (b = alpha), fast ESO: e follows e' + kp e + ki int(e) = 0."""
    kp, ki = 18.1409, 18.1413
    ctrl = IPIDController(kp, ki, 0.0, 0.1, 300.0, force_limit=1e6)
    tr = _toy_loop(ctrl, wobble=0.0, b=0.1)
    r1, r2 = np.roots([1.0, kp, ki])
    ts = np.arange(1, len(tr) + 1) * 1e-3
    for corner, y0 in enumerate((0.3, -0.2)):
        A, B = np.linalg.solve([[1.0, 1.0], [r1, r2]], [0.0, -y0])  # x = int e: x(0)=0, x'(0)=e(0)
        e13 = A * r1 * np.exp(r1 * ts) + B * r2 * np.exp(r2 * ts)
        err = np.abs(-np.array([y[corner] for y, _, _ in tr]) - e13)
        assert err.max() < 0.03 * abs(y0)           # the ESO's start-up transient
        assert err[500:].max() < 1e-3 * abs(y0)     # then eq. (13) to 0.1 %


def test_adaptive_law_drives_s_to_zero_on_a_toy_plant():
    """With an ESO too slow to help (1 rad/s), theta' = gamma s psi alone drives s to zero.

    The compensator's force reaches the plant through the true gain b = 0.004, not alpha =
    0.1 (it is kept out of the ESO's input), so gamma is scaled by alpha / b."""
    def rms_s(gamma, wobble, steps=12000):
        tr = _toy_loop(_mfaflc(gamma=gamma, eso_bandwidth=1.0, eta1=3.0), steps=steps,
                       wobble=wobble)
        s = np.array([s for _, _, s in tr])
        return np.sqrt((s[:1000] ** 2).mean()), np.sqrt((s[-2000:] ** 2).mean())
    _, fixed = rms_s(0.0, 0.0)
    start, adapted = rms_s(1000.0, 0.0)
    assert adapted < 1e-2 < fixed                     # unknown constant part: s -> 0
    assert adapted < 0.1 * start and adapted < 0.05 * fixed
    _, fixed_w = rms_s(0.0, 0.3)
    _, adapted_w = rms_s(1000.0, 0.3)
    assert adapted_w < 0.3 * fixed_w                  # time-varying part: s much smaller


def test_mfaflc_saturates_and_feeds_the_eso_the_applied_force():
    lim = 5.0
    ctrl = _mfaflc(force_limit=lim, gamma=10.0)
    _toy_loop(ctrl, steps=2000, limit=lim)
    # the ESO state advanced with the clipped force: re-run it on the commanded history
    ctrl2 = _mfaflc(force_limit=lim, gamma=10.0)
    y = np.array([0.3, -0.2])
    for k in range(50):
        u = ctrl2.update(k * 1e-3, meas(y), 1e-3)
        assert np.all(np.abs(u) <= lim)
        np.testing.assert_array_equal(ctrl2.u, u)
        y = y + (-2.0 * y + 0.5 + 0.004 * u) * 1e-3


def test_ipid_eso_sees_the_saturated_force():
    """A disturbance beyond the actuator: u sits at the limit and F_hat still equals the true F,
    because the ESO integrates the force actually applied (no observer windup)."""
    lim, alpha, dt = 10.0, 0.1, 1e-3
    ctrl = IPIDController(18.1409, 18.1413, 0.0, alpha, 200.0, force_limit=lim)
    y = np.zeros(2)
    F = np.array([3.0, -3.0])             # needs |u| = 30 N > 10 N to cancel
    for k in range(2000):
        u = ctrl.update(k * dt, meas(y), dt)
        assert np.all(np.abs(u) <= lim)
        y = y + (F + alpha * u) * dt
    np.testing.assert_allclose(u, [-lim, lim])
    np.testing.assert_allclose(ctrl.eso.F_hat, F, rtol=1e-6)
    # the error integral was clamped while saturated: its own share of u stays inside the limit
    assert np.all(np.abs(ctrl.ki * ctrl.integral / alpha) <= lim)


def test_mfaflc_pushes_against_body_velocity():
    ctrl = _mfaflc()
    u = ctrl.update(0.0, meas([0.1, -0.1]), 1e-3)
    assert u[0] < 0.0 < u[1]


@pytest.mark.parametrize('name', ['pid', 'ipid', 'mfaflc'])
def test_batched_update_equals_unbatched(name):
    entry = registry.get(name)
    batch, single = entry.create({'gamma': 10.0} if name == 'mfaflc' else {}), entry.create(
        {'gamma': 10.0} if name == 'mfaflc' else {})
    rng = np.random.default_rng(3)
    for k in range(300):
        y = rng.normal(0, 0.05, (2, 4))
        acc = rng.normal(0, 0.5, (2, 4))
        d = rng.normal(0, 0.05, (2, 4))
        ub = batch.update(k * 1e-3, meas(y, acc, d, acc), 1e-3)
        us = single.update(k * 1e-3, meas(y[:, 2], acc[:, 2], d[:, 2], acc[:, 2]), 1e-3)
        assert ub.shape == (2, 4) and us.shape == (2,)
        np.testing.assert_allclose(ub[:, 2], us, rtol=1e-10, atol=1e-9)
    batch.reset()
    assert batch.update(0.0, meas(np.zeros(2)), 1e-3).shape == (2,)


# --------------------------------------------------------------------- registry and config

def test_registry_lists_the_controllers_with_a_shared_force_limit():
    assert set(registry.CONTROLLERS) == {'passive', 'pid', 'ipid', 'mfaflc', 'skyhook',
                                         'groundhook', 'hybrid', 'lqr', 'lqg', 'hinf', 'mpc',
                                         'policy'}
    for entry in registry.CONTROLLERS.values():
        assert registry.FORCE_LIMIT in entry.parameters
        for spec in entry.parameters:
            assert spec.description and spec.validate(spec.default) is not None
    with pytest.raises(ValueError, match='mfaflc_node.fo_order'):
        registry.get('mfaflc').create({'fo_order': 2.5})


def test_yaml_values_equal_the_parameter_defaults():
    cfg = yaml.safe_load(CONFIG.read_text())
    for name, entry in registry.CONTROLLERS.items():
        section = cfg[entry.node_name]['ros__parameters']
        defaults = {s.name: s.default for s in entry.parameters}
        assert set(section) == set(defaults), name
        for key, value in section.items():
            want = defaults[key]
            if isinstance(want, tuple):
                assert tuple(value) == want, (name, key)
            else:
                assert value == want and type(value) is type(want), (name, key, value, want)


def test_yaml_has_a_comment_line_for_every_parameter():
    lines = CONFIG.read_text().splitlines()
    for i, line in enumerate(lines):
        text = line.strip()
        if ':' in text and not text.startswith('#') and text.split(':')[0] not in (
                'ros__parameters',) and not text.endswith(':'):
            assert lines[i - 1].strip().startswith('#'), f'no comment above: {text}'


def test_gains_are_runtime_settable_and_the_force_limit_is_not():
    from halfcar_controller import registry

    for entry in registry.CONTROLLERS.values():
        for spec in entry.parameters:
            assert spec.read_only == (spec.name == 'force_limit'), (entry.name, spec.name)


_ALLOCS = '''
import json
from numba.core.runtime import rtsys
from halfcar_bringup.run.graph import run_graph
from halfcar_bringup.run.spec import RunSpec
out = {}
for c in ('passive', 'mfaflc'):
    run_graph(*RunSpec.from_sources(c, 'random', 1.0).build(), 0.1, None)
    road, plant, ctrl = RunSpec.from_sources(c, 'random', 3.0).build()
    before = rtsys.get_allocation_stats().alloc
    run_graph(road, plant, ctrl, 2.0, None)
    out[c] = rtsys.get_allocation_stats().alloc - before
print(json.dumps(out))
'''


@pytest.mark.parametrize('lam, memory', [(1.5, 1.0), (1.27, 0.2), (1.8, 0.007)])
def test_mfaflc_surface_derivatives_are_the_gl_definition(lam, memory):
    """Order lambda - 1 by blocks and order lambda from it (`next_order`) are the two short-
    memory GL sums of the definition, window and prefill included: within 1e-13 of the sum of
    |w_j x_(k-j)| at every step, past the ring's and the blocks' wrap (L = 1000, 200, 7)."""
    from halfcar_controller.mfaflc import S_WORK

    dt = 1e-3
    ctrl = _mfaflc(lam=lam, memory=memory, fo_filter_hz=40.0)
    L = int(round(memory / dt))
    w = np.stack([gl_weights(q, L) * dt ** -q for q in (lam - 1.0, lam)])   # w[o, j]: x_(k-j)
    rng = np.random.default_rng(7)
    hist = None
    worst = 0.0
    for k in range(2600):
        ctrl.update(k * dt, meas(rng.normal(0.0, 0.3, 2)), dt)
        work = ctrl._S[0, -S_WORK:]
        sig, d = work[4:6].copy(), work[6:10].reshape(2, 2)   # d[o, corner]
        hist = np.tile(sig[:, None], (1, L)) if hist is None else np.roll(hist, 1, axis=1)
        hist[:, 0] = sig   # hist[c, j] = x_(k-j), the first sample before the start
        exact = w @ hist.T
        scale = np.abs(w) @ np.abs(hist.T)
        worst = max(worst, float(np.max(np.abs(d - exact) / scale)))
    assert worst < 1e-13, worst


def test_mfaflc_step_allocates_nothing():
    """The compiled MFAFLC step keeps its work arrays in the state: over 2000 steps of the
    compiled graph it makes no more NRT allocations than the passive car (nine a step before)."""
    import json
    import os
    import subprocess
    import sys

    from halfcar_plant import jit

    if not jit.COMPILED:
        pytest.skip('kernels not compiled')
    res = subprocess.run([sys.executable, '-c', _ALLOCS], capture_output=True, text=True,
                         env=dict(os.environ, NUMBA_NRT_STATS='1'), check=True)
    allocs = json.loads(res.stdout.splitlines()[-1])
    assert allocs['passive'] < 100, allocs
    assert allocs['mfaflc'] <= allocs['passive'], allocs


def test_mfaflc_suspension_inputs_learn_on_deflection_not_error():
    """fuzzy_inputs = 1: the rule base reads (d, d') through the input low-pass, not (x1, e).
    At d = d' = 0 the odd regressor is 0, so nothing is learned whatever the error; with a
    deflection the consequents move, and x1 follows d with the first-order filter's lag."""
    dt, hz = 1e-3, 5.0
    y = np.array([0.02, -0.01])
    still = _mfaflc(gamma=1.0e4, fuzzy_inputs=1, fuzzy_input_hz=hz)
    for k in range(200):
        still.update(k * dt, meas(y), dt)
    assert np.abs(still.theta).max() < 1e-12 and np.abs(still.f_hat).max() < 1e-12  # rounding
    error_inputs = _mfaflc(gamma=1.0e4)
    for k in range(200):
        error_inputs.update(k * dt, meas(y), dt)
    assert np.abs(error_inputs.theta).max() > 1e-3
    moved = _mfaflc(gamma=1.0e4, fuzzy_inputs=1, fuzzy_input_hz=hz)
    moved.update(0.0, meas(y), dt)
    d = np.array([0.01, -0.02])
    n = 100
    for k in range(1, n + 1):
        moved.update(k * dt, meas(y, defl=d, defl_rate=0.5 * d), dt)
    lag = (1.0 - (1.0 - np.exp(-2.0 * np.pi * hz * dt))) ** n
    np.testing.assert_allclose(moved.x1, d * (1.0 - lag), rtol=1e-12)
    assert np.abs(moved.theta).max() > 1e-3
