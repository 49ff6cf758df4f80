"""The compiled kernels against their own uncompiled source, and how they degrade."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from halfcar_bringup.run.graph import run_graph
from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_bringup.metrics.compute import compute_metrics
from halfcar_plant.rundata import RunBuffer
from halfcar_bringup.run import runner
from halfcar_bringup.run.presets import PRESETS
from halfcar_bringup.run.runner import Sinks
from halfcar_bringup.run.spec import RunSpec

from halfcar_plant import jit

ROADS = ('bump', 'sine', 'random')
CONTROLLERS = ('passive', 'pid', 'ipid', 'mfaflc', 'skyhook', 'groundhook', 'hybrid', 'lqr',
               'lqg', 'policy')


def simulate(spec):
    """(data, stats) of a run that keeps its samples."""
    result = runner.run(spec, Sinks(keep_data=True))
    return result.data, result.stats


_DUMP = textwrap.dedent('''
    import json, sys
    import numpy as np
    from halfcar_bringup.run.runner import Sinks, run as run_spec
    from halfcar_bringup.run.spec import RunSpec
    from halfcar_plant import jit
    out = {'status': jit.status()}
    for c in %r:
        for r in %r:
            run = run_spec(RunSpec.from_sources(c, r, 0.3), Sinks(keep_data=True)).data
            out[c + '_' + r] = np.column_stack(
                [run.position, run.velocity, run.force, run.heave_acc, run.corner_acc]).tolist()
    print(json.dumps(out))
''')


def _dump(env_extra):
    env = dict(os.environ, **env_extra)
    code = _DUMP % (CONTROLLERS, ROADS)
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout), res.stderr


@pytest.mark.skipif(not jit.COMPILED, reason='numba not importable or disabled here')
def test_compiled_equals_uncompiled_on_every_road_and_controller():
    """NUMBA_DISABLE_JIT=1 runs the same Python source; both agree to 1e-12 relative."""
    ref, _ = _dump({'NUMBA_DISABLE_JIT': '1'})
    assert ref.pop('status').startswith('pure Python')
    got = {}
    for c in CONTROLLERS:
        for r in ROADS:
            run, _ = simulate(RunSpec.from_sources(c, r, 0.3))
            got[f'{c}_{r}'] = np.column_stack(
                [run.position, run.velocity, run.force, run.heave_acc, run.corner_acc])
    for key, value in ref.items():
        a = np.asarray(value)
        scale = np.maximum(np.abs(a).max(axis=0), 1e-300)
        err = (np.abs(got[key] - a) / scale).max()
        assert err <= 1e-12, (key, err)


def test_unusable_cache_warns_once_and_still_runs(tmp_path):
    """No cache locator (NUMBA_CACHE_DIR below a regular file, no fallback locators)."""
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    code = textwrap.dedent('''
        import warnings
        warnings.simplefilter('always')
        from halfcar_bringup.run.runner import run
        from halfcar_bringup.run.spec import RunSpec
        stats = run(RunSpec.from_sources('mfaflc', 'sine', 0.05)).stats
        print(stats.steps)
    ''')
    env = dict(os.environ, NUMBA_CACHE_DIR=str(blocker / 'cache'),
               NUMBA_CACHE_LOCATOR_CLASSES='UserProvidedCacheLocator')
    env.pop('NUMBA_DISABLE_JIT', None)
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ['50']
    if jit.numba is not None:
        assert res.stderr.count('cannot be cached on disk') == 1, res.stderr[-2000:]


@pytest.mark.skipif(not jit.COMPILED, reason='numba compiles nothing here')
def test_a_run_does_not_import_scipy_linalg_and_blas_still_works_when_asked():
    """`jit.defer_blas_check`: a fresh process runs a kernel without importing scipy.linalg
    (numba's start-up check answered from scipy being installed), and a kernel that calls
    BLAS afterwards gets numba's full check (the import) and the right product."""
    code = textwrap.dedent('''
        import sys, json
        import numpy as np, numba
        from halfcar_bringup.run.runner import run
        from halfcar_bringup.run.spec import RunSpec
        steps = run(RunSpec.from_sources('pid', 'sine', 0.01)).stats.steps
        from numba.np import arraymath
        before = 'scipy.linalg' in sys.modules
        a = np.arange(12.0).reshape(3, 4)
        got = numba.njit(lambda x, y: np.dot(x, y))(a, a.T)
        print(json.dumps([steps, before, bool(arraymath._HAVE_BLAS),
                          'scipy.linalg' in sys.modules, bool(np.array_equal(got, a @ a.T))]))
    ''')
    env = dict(os.environ)
    env.pop('NUMBA_DISABLE_JIT', None)
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    assert json.loads(res.stdout.splitlines()[-1]) == [10, False, True, True, True]


def _per_step_signatures():
    """(module, kernel, argument types) of what a step of the batched loop runs, typed from
    arguments shaped as `graph.run_block` makes them (a kernel called only from compiled code
    has no signature of its own to read)."""
    import numba
    from halfcar_bringup.run.loop import VECTOR_WORK
    from halfcar_controller.mfaflc import P_FIXED, S_FIXED
    from halfcar_controller.mfaflc_lanes import LP, W_ROWS
    from halfcar_plant.rundata import RECORD_WIDTH

    def types(*args):
        return tuple(numba.typeof(a) for a in args)

    _, _, ctrl = RunSpec.from_sources('mfaflc', 'random', 0.05).build()
    kind, p, s = ctrl.kernel_args(1e-3)
    m, u, g = np.zeros(10), np.zeros(2), np.zeros(5)
    G, n, N = 2, 3, 2
    rows = lambda k: tuple(np.zeros((k, G)))   # noqa: E731 - rows8 / rows16 of run_block
    i64 = np.zeros(N, dtype=np.int64)
    block = (np.int64(kind), np.zeros((N, p.size)), np.zeros((N, s.size)), np.zeros((N, 12)),
             np.zeros((N, 5)), i64, np.zeros(N), np.zeros(N), np.zeros(G, dtype=np.int64),
             np.zeros(G, dtype=np.int64), np.zeros((12, G)), rows(8), rows(8), rows(16),
             np.zeros((2, G)), np.zeros((n, 4, G)), 1e-3, np.zeros((G, n, RECORD_WIDTH)),
             np.zeros((G, n), dtype=np.int64), np.zeros(G, dtype=np.int64), np.zeros(10),
             np.zeros(VECTOR_WORK), np.zeros((G, 2), dtype=np.int64), 0, n,
             np.zeros((P_FIXED, 8)), np.zeros(S_FIXED * LP), np.zeros(W_ROWS * LP),
             np.zeros((2, G)), i64[:G], i64[:G], i64[:G], np.zeros(2), np.zeros(4), 1)
    columns = (np.zeros((P_FIXED, 8)), np.zeros(S_FIXED * LP), np.zeros(W_ROWS * LP))
    return (('halfcar_bringup.run.loop', 'vector_block', types(*block)),
            ('halfcar_controller.mfaflc_lanes', 'lanes_gl',
             types(p, s, np.zeros(W_ROWS * LP), 0, u, np.zeros(4))),
            *(('halfcar_controller.mfaflc_lanes', name, types(*columns, 8, *extra))
              for name, extra in (('lanes_front', tuple(np.zeros(8) for _ in range(6))),
                                  ('lanes_grades', (np.zeros(8, dtype=np.int64),)),
                                  ('lanes_back', (1e-3,)))),
            ('halfcar_bringup.run.loop', 'controller_step',
             types(np.int64(kind), p, s, m, 1e-3, u)),
            ('halfcar_controller.mfaflc', 'mfaflc_step', types(p, s, m, 1e-3, u)),
            ('halfcar_controller.gl_partitioned', 'pgl_push',
             types(p[P_FIXED:], s, u, np.zeros(4))),
            ('halfcar_controller.pid', 'pid_step', types(p, s, m, 1e-3, u)),
            ('halfcar_plant.plant', 'gate_accept', types(g, 0.0, 0.0, 0.0, 1.0)),
            ('halfcar_plant.plant', 'gate_command', types(g, 0.0, 0.02)))


@pytest.mark.skipif(not jit.COMPILED, reason='numba compiles nothing here')
def test_the_per_step_kernels_count_no_references():
    """`jit.kernel(nrt=False)`: what a step of the batched loop runs (the loop, the
    controllers, the GL sum, MFAFLC's loops across vehicles and their per-vehicle part, the
    command gate) compiles without one reference count of an array view; the same source
    compiled with numba's runtime has them (the check can fail)."""
    import importlib

    import numba

    def llvm(func, sig, **options):   # a fresh compile: a dispatcher loaded from the cache
        fresh = numba.njit(cache=False, **options)(func)   # has no IR to show
        fresh.compile(sig)
        return fresh.inspect_llvm(sig)

    checked = []
    for module, name, sig in _per_step_signatures():
        d = getattr(importlib.import_module(module), name)
        options = {k: v for k, v in d.targetoptions.items() if k not in ('cache', 'nopython')}
        assert options.get('_nrt') is False, name
        ir = llvm(d.py_func, sig, **options)
        assert 'NRT_incref' not in ir and 'NRT_decref' not in ir, name
        checked.append(name)
        if name == 'mfaflc_step':
            counted = {k: v for k, v in options.items() if k != '_nrt'}
            assert 'NRT_incref' in llvm(d.py_func, sig, **counted)
    assert len(checked) == 11


def test_without_numba_the_code_runs_as_python_and_says_so_once(tmp_path):
    (tmp_path / 'numba.py').write_text('raise ImportError("numba hidden for this test")\n')
    code = textwrap.dedent('''
        import warnings
        warnings.simplefilter('always')
        from halfcar_plant import jit
        from halfcar_bringup.run.runner import run
        from halfcar_bringup.run.spec import RunSpec
        stats = run(RunSpec.from_sources('pid', 'bump', 0.02)).stats
        print(jit.status(), stats.steps)
    ''')
    env = dict(os.environ, PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert 'numba not importable' in res.stdout and res.stdout.split()[-1] == '20'
    assert res.stderr.count('numba is not importable') == 1


@pytest.mark.parametrize('road', ROADS)
@pytest.mark.parametrize('controller', ['passive', 'ipid', 'mfaflc'])
@pytest.mark.parametrize('known_length', [True, False, 'streamed'])
def test_accumulator_equals_compute_metrics(controller, road, known_length, monkeypatch):
    """Every key to 1e-9 relative, except the Wk RMS (causal IIR against the periodic
    spectrum weighting of compute_metrics): within 1 % (docs/metrics.md).  'streamed': the
    FFT peaks through the band DFT that records longer than RECORD_FFT_SAMPLES take."""
    if known_length == 'streamed':
        from halfcar_bringup.metrics import accumulator
        monkeypatch.setattr(accumulator, 'RECORD_FFT_SAMPLES', 0)
    spec = RunSpec.from_sources(controller, road, None if road != 'random' else 6.0)
    r, plant, ctrl = spec.build()
    duration = spec.duration
    sc = PRESETS[road]
    n = int(round(duration / plant.dt))
    acc = MetricsAccumulator(plant.params, plant.dt, sc.steady_state_from, bump=(road == 'bump'),
                             samples=n if known_length else None)
    buf = RunBuffer()
    run_graph(r, plant, ctrl, duration, [buf, acc], block_steps=777)
    ref = compute_metrics(buf.data(), plant.params, sc.steady_state_from, bump=(road == 'bump'))
    got = acc.result()
    assert list(got) == list(ref)
    for k, v in ref.items():
        if isinstance(v, float) and math.isnan(v):
            assert math.isnan(got[k]), k
        elif '_wk_rms_' in k:
            assert got[k] == pytest.approx(v, rel=1e-2), k
            assert got[k] != v
        else:
            assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-300), k


def test_block_size_does_not_change_the_run():
    def run(block):
        spec = RunSpec.from_sources('mfaflc', 'random', 2.5)
        r, plant, ctrl = spec.build()
        duration = spec.duration
        buf = RunBuffer()
        run_graph(r, plant, ctrl, duration, buf, block_steps=block)
        return buf.data()
    a, b = run(1000), run(333)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.force, b.force)


def test_graph_stops_at_the_first_nonfinite_state():
    r, plant, ctrl = RunSpec.from_sources('passive', 'sine', 1.0).build()
    buf = RunBuffer()

    class Blow:
        """Wraps the road: a NaN road height at step 123 makes the state non-finite."""

        def sample_block(self, k0, n, dt):
            out = r.sample_block(k0, n, dt)
            hit = 123 - k0
            if 0 <= hit < n:
                out[hit, 0] = math.nan
            return out

    stats = run_graph(Blow(), plant, ctrl, 1.0, buf, block_steps=100)
    assert stats.nonfinite is not None and 't = 0.123000 s' in stats.nonfinite
    assert 'tyre_deflection[front]' in stats.nonfinite
    assert stats.steps == 123 and len(buf.data()) == 123
    assert np.isfinite(buf.data().position).all()


def test_a_plain_runs_metrics_equal_those_of_its_kept_samples():
    """Without sinks a run goes in 10,000-step blocks, with kept samples in 1,000-step ones:
    the accumulator gives the same metrics, and they match `compute_metrics` of the samples."""
    light = RunSpec.from_sources('mfaflc', 'bump', 1.0, plant={'sprung_mass': 450.0})
    heavy = RunSpec.from_sources('mfaflc', 'bump', 1.0, plant={'sprung_mass': 550.0})
    plain = runner.run(heavy)
    kept = runner.run(heavy, Sinks(keep_data=True))
    assert plain.stats.steps == 1000 and plain.stats.nonfinite is None and plain.data is None
    assert plain.metrics.keys() == kept.metrics.keys()
    for k, v in plain.metrics.items():
        assert v == kept.metrics[k] or (v != v and kept.metrics[k] != kept.metrics[k]), k
    ref = compute_metrics(kept.data, heavy.build()[1].params, bump=True)
    assert plain.metrics['heave_acc_peak_mps2'] == pytest.approx(ref['heave_acc_peak_mps2'],
                                                                 rel=1e-12)
    assert runner.run(light).metrics['heave_acc_peak_mps2'] != plain.metrics['heave_acc_peak_mps2']


def test_per_step_api_matches_the_compiled_loop():
    """The nodes' path (Plant.step/outputs, CommandGate, update, road.sample) equals the loop."""
    from halfcar_bringup.run.graph import _python_block

    spec = RunSpec.from_sources('mfaflc', 'random', 0.5)
    r1, p1, c1 = spec.build()
    d = spec.duration
    buf = RunBuffer()
    run_graph(r1, p1, c1, d, buf)
    r2, p2, c2 = spec.build()
    from halfcar_plant.plant import CommandGate
    from halfcar_bringup.run.graph import GraphStats
    block, steps, code = _python_block(r2, p2, c2, CommandGate(2500.0, 0.02), 500, GraphStats())
    assert steps == 500 and code == -1
    np.testing.assert_array_equal(block.position, buf.data().position)
    np.testing.assert_array_equal(block.force, buf.data().force)


def test_the_kernel_cache_follows_every_kernel_source(tmp_path, monkeypatch):
    """numba checks only a kernel's own file: the cache directory must change with any kernel
    file of the packages (a caller's cache would hold a changed callee's old code)."""
    from halfcar_plant import jit

    pkg = tmp_path / 'kpkg'
    pkg.mkdir()
    (pkg / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('@kernel\ndef f(x):\n    return x\n')
    (pkg / 'b.py').write_text('def g(x):\n    return x\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    first = jit.kernel_fingerprint(('kpkg',))
    (pkg / 'b.py').write_text('def g(x):\n    return 2 * x\n')   # no kernel in it
    assert jit.kernel_fingerprint(('kpkg',)) == first
    (pkg / 'a.py').write_text('@kernel\ndef f(x):\n    return x + 1\n')
    second = jit.kernel_fingerprint(('kpkg',))
    assert second != first
    (pkg / 'sub').mkdir()   # a subpackage's kernels too (run/ calls metrics/)
    (pkg / 'sub' / '__init__.py').write_text('')
    (pkg / 'sub' / 'c.py').write_text('@kernel\ndef h(x):\n    return x\n')
    third = jit.kernel_fingerprint(('kpkg',))
    assert third != second
    (pkg / 'sub' / 'c.py').write_text('@kernel\ndef h(x):\n    return -x\n')
    assert jit.kernel_fingerprint(('kpkg',)) != third
    assert jit.cache_dir().endswith('kernels-' + jit.kernel_fingerprint())
