"""The policy controller: its law against numpy, its file checks, the committed policy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from halfcar_bringup.cli import main as cli
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller import registry
from halfcar_controller.base import MEASUREMENT_SIZE
from halfcar_controller.policy import (DEFAULT_POLICY, PolicyController, load_policy,
                                       save_policy)
from halfcar_plant.parameters import ParameterError
from halfcar_plant.rundata import Measurement

N = MEASUREMENT_SIZE
SCALE = np.array([0.05, 0.05, 0.5, 0.5, 5.0, 5.0, 0.05, 0.05, 0.5, 0.5])


def measurement(m):
    return Measurement(m[0:2], m[2:4], m[4:6], m[6:8], m[8:10])


def numpy_policy(arrays, m, limit):
    """The law of the module docstring written with numpy (the reference)."""
    x = (m - arrays['mean']) / arrays['scale']
    if 'W' in arrays:
        v = arrays['W'] @ x + arrays['b']
    else:
        v = arrays['W2'] @ np.tanh(arrays['W1'] @ x + arrays['b1']) + arrays['b2']
    return np.clip(v, -limit, limit)


@pytest.fixture
def mlp_file(tmp_path):
    rng = np.random.default_rng(4)
    path = tmp_path / 'mlp.npz'
    save_policy(path, rng.normal(0, 0.01, N), SCALE, W1=rng.normal(0, 1, (6, N)),
                b1=rng.normal(0, 1, 6), W2=rng.normal(0, 900, (2, 6)), b2=rng.normal(0, 50, 2))
    return path


@pytest.fixture
def linear_file(tmp_path):
    rng = np.random.default_rng(5)
    path = tmp_path / 'linear.npz'
    save_policy(path, np.zeros(N), SCALE, rng.normal(0, 800, (2, N)), rng.normal(0, 10, 2))
    return path


@pytest.mark.parametrize('which', ['linear_file', 'mlp_file'])
def test_the_kernel_is_the_numpy_law_and_saturates(which, request):
    path = request.getfixturevalue(which)
    arrays = load_policy(path)
    ctrl = PolicyController(path, force_limit=2500.0)
    rng = np.random.default_rng(1)
    saturated = 0
    for _ in range(200):
        m = rng.normal(0.0, 3.0, N) * SCALE
        u = ctrl.update(0.0, measurement(m), 1e-3)
        want = numpy_policy(arrays, m, 2500.0)
        np.testing.assert_allclose(u, want, rtol=1e-12, atol=1e-9)
        saturated += int(np.any(np.abs(want) == 2500.0))
    assert 0 < saturated < 200   # both sides of the clip were exercised


def test_the_law_runs_uncompiled_as_compiled(mlp_file, linear_file):
    """NUMBA_DISABLE_JIT=1: the same source, the same forces (to 1e-12)."""
    code = textwrap.dedent(f'''
        import json, numpy as np
        from halfcar_controller.policy import PolicyController
        from halfcar_plant import jit
        from halfcar_plant.rundata import Measurement
        rng = np.random.default_rng(2)
        out = [jit.status()]
        for path in {[str(mlp_file), str(linear_file)]!r}:
            c = PolicyController(path)
            for _ in range(20):
                m = rng.normal(0.0, 0.3, 10)
                out.append(c.update(0.0, Measurement(m[0:2], m[2:4], m[4:6], m[6:8],
                                                     m[8:10]), 1e-3).tolist())
        print(json.dumps(out))
    ''')
    got = []
    for env in ({'NUMBA_DISABLE_JIT': '1'}, {}):
        e = {k: v for k, v in os.environ.items() if k != 'NUMBA_DISABLE_JIT'}
        res = subprocess.run([sys.executable, '-c', code], env={**e, **env},
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        got.append(json.loads(res.stdout))
    assert got[0][0].startswith('pure Python')
    np.testing.assert_allclose(np.array(got[0][1:]), np.array(got[1][1:]), rtol=1e-12,
                               atol=1e-9)


def _bad(tmp_path, name, **arrays):
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize('case,why', [
    ('missing', 'no such file'),
    ('text', 'not a numpy .npz'),
    ('no_scale', 'no array scale'),
    ('shape', 'array W has shape (3, 10)'),
    ('nan', 'array b has a non-finite value'),
    ('zero_scale', 'scale has a value <= 0'),
    ('too_wide', 'with 1 <= H <= 256'),
])
def test_a_bad_policy_file_is_one_line_naming_the_parameter(tmp_path, case, why):
    ok = dict(mean=np.zeros(N), scale=SCALE, W=np.zeros((2, N)), b=np.zeros(2))
    path = {
        'missing': tmp_path / 'nope.npz',
        'text': tmp_path / 'text.npz',
        'no_scale': _bad(tmp_path, 'a.npz', mean=ok['mean'], W=ok['W'], b=ok['b']),
        'shape': _bad(tmp_path, 'b.npz', **{**ok, 'W': np.zeros((3, N))}),
        'nan': _bad(tmp_path, 'c.npz', **{**ok, 'b': np.array([0.0, np.nan])}),
        'zero_scale': _bad(tmp_path, 'd.npz', **{**ok, 'scale': np.zeros(N)}),
        'too_wide': _bad(tmp_path, 'e.npz', mean=ok['mean'], scale=SCALE,
                         W1=np.zeros((300, N)), b1=np.zeros(300), W2=np.zeros((2, 300)),
                         b2=np.zeros(2)),
    }[case]
    if case == 'text':
        path.write_text('not a zip')
    with pytest.raises(ParameterError, match='policy_node.policy_file') as err:
        load_policy(path)
    assert why in str(err.value) and '\n' not in str(err.value)


def test_the_cli_refuses_a_missing_policy_file_with_one_line(tmp_path, capsys):
    status = cli.main(['run', '--controller', 'policy', '--road', 'bump', '--no-bag',
                       '--quiet', '--set', f'policy_node.policy_file={tmp_path / "x.npz"}'])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and 'policy_node.policy_file' in err[0]


def test_the_policy_runs_through_halfcar_run_with_a_file(tmp_path, linear_file, capsys):
    status = cli.main(['run', '--controller', 'policy', '--road', 'bump', '--duration', '0.5',
                       '--out', str(tmp_path), '--quiet', '--json',
                       '--set', f'policy_node.policy_file={linear_file}'])
    out = capsys.readouterr().out
    assert status == 0 and (tmp_path / 'policy_bump').is_dir()
    metrics = json.loads(out)
    assert metrics['force_ratio'] > 0.0   # the file's law acted (a zero policy gives 0)


def test_the_packaged_policy_is_the_default():
    assert DEFAULT_POLICY.is_file()
    spec = RunSpec.from_sources('policy', 'bump')
    assert spec.controller_values['policy_file'] == ''
    assert registry.get('policy').create().arrays.keys() == load_policy(DEFAULT_POLICY).keys()


COMFORT = 'heave_acc_wk_rms_mps2'
LIMITS = ('tyre_load_ratio_front', 'tyre_load_ratio_rear', 'deflection_ratio_front',
          'deflection_ratio_rear')


@pytest.mark.parametrize('road', ['bump', 'sine', 'random'])
def test_the_committed_policy_beats_the_passive_car_within_every_limit(road):
    """On each preset: a lower Wk-weighted RMS heave acceleration than the passive car,
    no tyre lifting, no travel beyond the limit, the force within its limit."""
    policy = run(RunSpec.from_sources('policy', road), Sinks()).metrics
    passive = run(RunSpec.from_sources('passive', road), Sinks()).metrics
    assert policy[COMFORT] < passive[COMFORT], (policy[COMFORT], passive[COMFORT])
    assert all(policy[k] < 1.0 for k in LIMITS), {k: policy[k] for k in LIMITS}
    assert policy['force_ratio'] <= 1.0
