"""LQR and LQG: the nonlinear closed loop against python-control's linear prediction.

The simulation is the embedded graph (compiled plant, RK4 at 1 ms, the controller's
kernel) on a small sine road (1 mm, so the model is linear to ~1e-6); the amplitude of
z''c and theta'' is fitted over whole periods after the transient.  The prediction is
the discrete closed loop that the graph runs, built in python-control: the ZOH plant, the
controller's own matrices, the measured accelerations taking the force of the step
before, z02 = z01 delayed by L / V (the spatial road).  LQR is also checked against the
continuous closed loop A - B K of its design: the sampled law is the designed one.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

control = pytest.importorskip('control')

from halfcar_bringup.run.runner import Sinks, run  # noqa: E402
from halfcar_bringup.run.spec import RunSpec  # noqa: E402
from halfcar_controller import linear_model as lm  # noqa: E402
from halfcar_controller import registry  # noqa: E402
from halfcar_controller.lqr import zoh  # noqa: E402

FREQS = (0.5, 1.0, 2.0, 4.0, 8.5, 13.0, 19.0)
"""Hz over 0.5-20, away from f (L / V) = k / 2 (V 15 m/s, L 3 m), where the front and rear
inputs cancel in heave (2.5, 7.5, ... Hz) or in pitch (5, 10, ... Hz) and a dB is noise."""
AMPLITUDE = 1.0e-3
SPEED, WHEELBASE, DT = 15.0, 3.0, 1.0e-3


def simulated(controller, f):
    """Amplitudes of z''c and theta'' [m/s^2, rad/s^2] in steady state on a sine road of f Hz."""
    periods = max(2, int(np.ceil(2.0 * f)))   # at least 2 periods and 1 s
    settle = 4.0
    duration = settle + periods / f
    src = [{'road_node': {'sine_frequency': f, 'sine_amplitude': AMPLITUDE}}]
    data = run(RunSpec.from_sources(controller, 'sine', duration, src),
               Sinks(keep_data=True)).data
    t = np.asarray(data.t)
    keep = t >= duration - periods / f - 1e-9
    w = 2 * np.pi * f
    basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())])
    out = []
    for sig in (data.heave_acc, data.pitch_acc):
        coef = np.linalg.lstsq(basis, np.asarray(sig)[keep], rcond=None)[0]
        out.append(np.hypot(coef[0], coef[1]))
    return np.array(out)


def predicted(core, f):
    """|z''c|, |theta''| per metre of road from the discrete closed loop of the graph."""
    sys = lm.linear_halfcar()
    Ad, Bd = zoh(None, DT)
    Ac, Bc, Cc, Dc, Ec = (np.atleast_2d(M) for M in core.design(DT))
    n = 0 if Ac.size == 0 else Ac.shape[0]
    Ac, Bc, Cc, Ec = (M.reshape(s) for M, s in ((Ac, (n, n)), (Bc, (n, 10)), (Cc, (2, n)),
                                                   (Ec, (n, 2))))
    mrows = list(lm.MEASUREMENT)
    Cm, Dmu, Dmr = sys.C[mrows], sys.D[mrows][:, :2], sys.D[mrows][:, 2:]
    # closed-loop state [x (8), xc (n), u_prev (2)]; input z0 (2); u = Cc xc + Dc m
    N = 8 + n + 2
    Ux = np.hstack([Dc @ Cm, Cc, Dc @ Dmu])        # u as a row map of the state
    Uz = Dc @ Dmr                                   # and of the road
    A = np.zeros((N, N))
    B = np.zeros((N, 2))
    A[:8] = np.hstack([Ad, np.zeros((8, n + 2))]) + Bd[:, :2] @ Ux
    B[:8] = Bd[:, 2:] + Bd[:, :2] @ Uz
    A[8:8 + n] = np.hstack([Bc @ Cm, Ac, Bc @ Dmu]) + Ec @ Ux
    B[8:8 + n] = Bc @ Dmr + Ec @ Uz
    A[8 + n:] = Ux
    B[8 + n:] = Uz
    # the recorded accelerations: outputs at t_k with the force of the step before
    Cy = np.hstack([sys.C[0:2], np.zeros((2, n)), sys.D[0:2, :2]])
    cl = control.ss(A, B, Cy, np.zeros((2, 2)), DT)
    return _road_gain(cl, f, np.exp(1j * 2 * np.pi * f * DT))


def _road_gain(sys, f, s):
    """|H1 + H2 e^{-j w L/V}| of a system with inputs (z01, z02), evaluated at s (or z)."""
    H = np.asarray(sys(s)).reshape(2, 2)
    phasor = np.array([1.0, np.exp(-1j * 2 * np.pi * f * WHEELBASE / SPEED)])
    return np.abs(H @ phasor)


def db(x):
    return 20 * np.log10(x)


@pytest.fixture(scope='module')
def cores():
    return {name: registry.get(name).create() for name in ('lqr', 'lqg')}


@pytest.mark.parametrize('name', ['lqr', 'lqg'])
def test_small_amplitude_response_equals_the_closed_loop_prediction(cores, name):
    core = cores[name]
    worst = []
    for f in FREQS:
        sim = simulated(name, f) / AMPLITUDE
        want = predicted(core, f)
        err = db(sim) - db(want)
        assert np.all(np.abs(err) < 1.0), (name, f, sim, want, err)
        worst.append(np.abs(err).max())
    # the agreement is far better than the 1 dB asked: the loop is the one predicted
    assert max(worst) < 0.1, worst


def test_lqr_sampled_law_is_the_continuous_design(cores):
    """A - B K of the continuous design, z''c and theta'' = Cz (A - B K) x + ... at s = j w."""
    K = cores['lqr'].K
    sys = lm.linear_halfcar()
    A = sys.A - sys.B[:, :2] @ K
    C = sys.C[0:2] - sys.D[0:2, :2] @ K
    cl = control.ss(A, sys.B[:, 2:], C, sys.D[0:2, 2:])
    for f in FREQS:
        sampled = predicted(cores['lqr'], f)
        continuous = _road_gain(cl, f, 1j * 2 * np.pi * f)
        assert np.all(np.abs(db(sampled) - db(continuous)) < 1.0), (f, sampled, continuous)


def test_lqr_beats_the_passive_car_at_the_body_modes(cores):
    """The design does something: at 1 Hz LQR's heave gain is well below the passive car's."""
    sys = lm.linear_halfcar()
    passive = control.ss(sys.A, sys.B[:, 2:], sys.C[0:2], sys.D[0:2, 2:])
    f = 1.0
    assert (predicted(cores['lqr'], f)[0]
            < 0.5 * _road_gain(passive, f, 1j * 2 * np.pi * f)[0])


def test_lqg_filter_is_stable_and_uses_no_height(cores):
    core = cores['lqg']
    A, B, C, D, E = core.design(DT)
    assert np.abs(np.linalg.eigvals(A[:8, :8])).max() < 1.0
    # the corner heights (m[0:2]) reach neither the filter nor the force
    assert np.all(B[:, 0:2] == 0.0) and np.all(D[:, 0:2] == 0.0)


_DESIGN_HASH = '''
import hashlib
import numpy as np
from halfcar_controller import registry
mats = registry.get('lqg').create().design(1e-3)
print(hashlib.sha256(b''.join(np.ascontiguousarray(m).tobytes() for m in mats)).hexdigest())
'''


def test_the_design_is_the_same_bits_whatever_the_blas_threads():
    """The ROS node and `halfcar run` (which keeps OpenBLAS to one thread) must design the same
    filter to the bit, or their bags differ: np.linalg.inv did not (1 vs 2 threads)."""
    got = set()
    for threads in ('1', '2'):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads)
        res = subprocess.run([sys.executable, '-c', _DESIGN_HASH], env=env, capture_output=True,
                             text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        got.add(res.stdout.strip())
    assert len(got) == 1, got


def test_the_blas_free_product_and_solve_are_the_linear_algebra():
    from halfcar_controller.lqr import _dot, _solve

    rng = np.random.default_rng(3)
    a, b, c = rng.normal(size=(8, 6)), rng.normal(size=(6, 10)), rng.normal(size=(10, 3))
    np.testing.assert_allclose(_dot(a, b, c), a @ b @ c, rtol=1e-12, atol=1e-12)
    S = rng.normal(size=(8, 8))
    S = S @ S.T + 0.1 * np.eye(8)
    B = rng.normal(size=(8, 4))
    np.testing.assert_allclose(S @ _solve(S, B), B, atol=1e-10)
    P = np.eye(3)[[2, 0, 1]] * [1e-9, 1.0, 5.0]       # needs the pivoting
    np.testing.assert_allclose(_solve(P, np.eye(3)), np.linalg.inv(P), rtol=1e-12)
