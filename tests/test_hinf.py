"""H-infinity: the achieved norm, and the nonlinear car's response against the linear design.

The design runs once per process (`hinf.synthesise` is cached, about 1-3 s here).
"""

import math

import numpy as np
import pytest

control = pytest.importorskip('control')
pytest.importorskip('slycot')

from halfcar_bringup.run.runner import Sinks, run  # noqa: E402
from halfcar_bringup.run.spec import RunSpec  # noqa: E402
from halfcar_controller import hinf, registry  # noqa: E402
from halfcar_controller import linear_model as lm  # noqa: E402

HEAVE, TYRE_F = 0, 14
"""Rows of `linear_model.OUTPUTS`: zc'' and the front dynamic tyre load."""


@pytest.fixture(scope='module')
def design():
    return hinf.synthesise(hinf.HinfWeights())


def _weighted_response(w, design, freqs_hz):
    """sigma_max of T_zw(jw) = P11 + P12 K (I - P22 K)^-1 P21, from P and K evaluated apart."""
    P = control.ss(*hinf.generalised_plant(w))
    K = control.ss(design.Ak, design.Bk, design.Ck, design.Dk)
    out = []
    for f in freqs_hz:
        p = P(2j * math.pi * f)
        k = K(2j * math.pi * f)
        p11, p12, p21, p22 = p[:8, :6], p[:8, 6:], p[8:, :6], p[8:, 6:]
        t = p11 + p12 @ k @ np.linalg.solve(np.eye(4) - p22 @ k, p21)
        out.append(np.linalg.svd(t, compute_uv=False)[0])
    return np.array(out)


def test_the_achieved_norm_is_proved_and_near_the_optimum(design):
    w = hinf.HinfWeights()
    freqs = np.logspace(-2, 3, 2000)
    sigma = _weighted_response(w, design, freqs)
    # the reported norm is the closed loop's peak (its frequency too), and below gamma
    assert sigma.max() <= design.norm * (1 + 1e-6)
    assert sigma.max() >= design.norm * 0.99
    assert abs(freqs[sigma.argmax()] - design.peak_hz) < 0.05 * design.peak_hz
    assert design.norm <= design.gamma
    # the bisection's bracket: gamma proved, lower refuted, within 2 %
    assert design.gamma - design.lower <= 0.02 * design.gamma + 1e-12
    assert hinf._attempt(hinf.generalised_plant(w), design.lower) is None
    # the controller stabilises the nominal linear car
    Acl = hinf.closed_loop(design, lm.ROAD, (HEAVE,))[0]
    assert np.linalg.eigvals(Acl).real.max() < 0.0


def test_gamma_grows_when_a_weight_asks_more(design):
    more = hinf.synthesise(hinf.HinfWeights(heave_weight=4.0))
    assert more.gamma > 1.5 * design.gamma


def _measured_gain(f, amplitude=1e-3, duration=14.0, settle=8.0):
    """|output / road height| at `f` [Hz] of the nonlinear car under H-inf: a sine road
    at the speed V = 3 m * f that puts the rear wheel one period behind the front (so
    in phase with it), the last whole periods fitted."""
    road = {'sine_frequency': f, 'sine_amplitude': amplitude, 'speed': 3.0 * f}
    spec = RunSpec.from_sources('hinf', 'sine', duration, [{'road_node': road}])
    result = run(spec, Sinks(keep_data=True))
    assert result.metrics['hinf_norm'] <= result.metrics['hinf_gamma']   # reported per run
    data = result.data
    t = np.asarray(data.t)
    periods = math.floor((duration - settle) * f)
    keep = t >= duration - periods / f - 1e-9
    basis = np.column_stack([np.sin(2 * math.pi * f * t[keep]),
                             np.cos(2 * math.pi * f * t[keep]), np.ones(keep.sum())])
    # The plant's outputs at t_k carry the force of the step before (SPEC section 3: they
    # are published before u_k); the car's heave acceleration over [t_k, t_k+1] has u_k.
    u = np.asarray(data.force).sum(axis=1)
    heave = np.asarray(data.heave_acc) + np.diff(u, prepend=0.0) / float(spec.plant['sprung_mass'])
    gains = []
    for y in (heave, np.asarray(data.tyre_load)[:, 0]):
        c = np.linalg.lstsq(basis, y[keep], rcond=None)[0]
        gains.append(math.hypot(c[0], c[1]) / amplitude)
    return np.array(gains)


def test_nonlinear_response_follows_the_design_within_1_db(design):
    freqs = [0.5, 1.0, 2.0, 4.0, 7.0, 10.0, 14.0, 20.0]
    A, B, C, D = hinf.closed_loop(design, lm.ROAD, (HEAVE, TYRE_F))
    predicted = control.ss(A, B, C, D)
    for f in freqs:
        h = predicted(2j * math.pi * f)
        want = np.abs(h.sum(axis=1))           # both wheels on the same height
        got = _measured_gain(f)
        db = 20 * np.log10(got / want)
        assert np.all(np.abs(db) < 1.0), (f, got, want, db)
    # and the controller acts: at the body mode the heave gain is below the passive car's
    passive = control.ss(*lm.linear_halfcar().select(lm.ROAD, (HEAVE,)))
    s = 2j * math.pi * 1.0
    assert np.abs(predicted(s)[0].sum()) < 0.7 * np.abs(passive(s)[0].sum())


def test_registry_builds_it_with_its_gamma_and_refuses_a_bad_weight():
    ctrl = registry.get('hinf').create({'heave_weight': 1.0})
    assert ctrl.norm <= ctrl.gamma and ctrl.gamma > 0
    with pytest.raises(ValueError, match=r'hinf_node\.force_weight.*1e-09'):
        registry.get('hinf').create({'force_weight': 1e-9})
