"""What the sweep's speed rests on (issue 9) must not change a number or lose a figure.

The band DFT kernel with the bins innermost gives the bits of one bin at a
time; the kernels release the GIL (threads of the local cluster run at once);
the figure child process draws what `write_figures` draws, and falls back to
drawing here when it cannot.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from halfcar_bringup.report import sweep_figures as sweep_report
from halfcar_bringup.report import figure_child
from halfcar_bringup.metrics.stream import _phase, band_dft_add
from halfcar_plant import jit


def _one_bin_at_a_time(S, x, w, anchor, step):
    """The kernel's sums as first written: bins outermost (the reference order)."""
    C = x.shape[0]
    for q in range(anchor.shape[0]):
        p, r = anchor[q], step[q]
        acc = [0j] * (C + 1)
        for m in range(w.shape[0]):
            wm = w[m]
            for c in range(C):
                acc[c] += (x[c, m] * wm) * p
            acc[C] += wm * p
            p = p * r
        for c in range(C + 1):
            S[c, q] += acc[c]


@pytest.mark.parametrize('K,B', [(1, 1), (3, 17), (16, 1024), (64, 300)])
def test_band_dft_kernel_gives_the_bits_of_one_bin_at_a_time(K, B):
    rng = np.random.default_rng(K * 1000 + B)
    n = 10_000
    x = rng.normal(size=(2, B))
    w = rng.random(B)
    bins = np.arange(5, 5 + K)
    anchor, step = _phase(bins * 2048, n), _phase(bins, n)
    S0 = rng.normal(size=(3, K)) + 1j * rng.normal(size=(3, K))
    got, ref = S0.copy(), S0.copy()
    band_dft_add(got, x, w, anchor, step)
    _one_bin_at_a_time(ref, x, w, anchor, step)
    np.testing.assert_array_equal(got.view(float), ref.view(float))


@pytest.mark.skipif(not jit.COMPILED, reason='only compiled kernels release the GIL')
def test_the_closed_loop_releases_the_gil_and_short_kernels_keep_it(monkeypatch):
    """A Python thread counts while this one is inside `graph.run_block` or a pass over a
    block (`window_pass`: the metrics' one pass), not inside a short kernel
    (`band_dft_add`, one bin of a block, called on the same samples).

    With a switch interval far longer than the call, a kernel that holds the GIL lets
    no tick happen during it. The closed loop drives 30 s (tens of ms inside the kernel),
    so the waiting thread has time to wake on a busy machine: a 2 s drive (2 ms) once
    ended before the counter was scheduled, and nothing was counted.
    """
    import sys

    from halfcar_bringup.run import graph
    from halfcar_bringup.metrics.compute import WK_PARAMS
    from halfcar_bringup.metrics.stream import band_dft_add
    from halfcar_bringup.metrics.weighting import WkFilter
    from halfcar_bringup.metrics.window_pass import WindowStats
    from halfcar_plant.rundata import RunData
    from halfcar_bringup.run.runner import run
    from halfcar_bringup.run.spec import RunSpec

    run(RunSpec.from_sources('mfaflc', 'random', 2.0))   # compiled (or loaded) first
    spec = RunSpec.from_sources('mfaflc', 'random', 30.0)
    n = 200_000   # 50 MB of record rows; the pass takes ~10 ms
    rows = np.random.default_rng(0).normal(size=(n, 31))
    x = np.ascontiguousarray(rows[:, 5])
    out, out2 = np.empty(n), np.empty(n)
    filters = (WkFilter(1e-3, WK_PARAMS), WkFilter(1e-3, WK_PARAMS))

    def one_pass(m):
        WindowStats(1e-3, [1.0, 1.0], 1.0).add(RunData.from_record(rows[:m], copy=False),
                                                out[:m], out2[:m], filters)

    pair, acc, unit = np.stack([x, x]), np.zeros((3, 1), complex), np.ones(1, complex)

    def one_bin(m):
        band_dft_add(acc, pair[:, :m], x[:m], unit, unit)

    one_pass(10)
    one_bin(10)
    ticks = [0]
    done = threading.Event()
    seen = {}
    inner = graph.run_block

    def timed(*args):
        before = ticks[0]
        got = inner(*args)
        seen.setdefault('loop', []).append(ticks[0] - before)
        return got

    def count():
        while not done.is_set():
            ticks[0] += 1
            if ticks[0] % 1000 == 0:   # hand the GIL back at once when asked (not after 0.5 s)
                time.sleep(0)

    monkeypatch.setattr(graph, 'run_block', timed)
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.5)
    try:
        t = threading.Thread(target=count)
        t.start()
        while ticks[0] == 0:
            time.sleep(0.001)
        before = ticks[0]
        one_bin(n)
        seen['short'] = ticks[0] - before
        time.sleep(0.01)
        before = ticks[0]
        one_pass(n)
        seen['block'] = ticks[0] - before
        time.sleep(0.01)
        run(spec)
        done.set()
        t.join()
    finally:
        sys.setswitchinterval(old)
    assert seen['short'] == 0, seen
    assert seen['block'] > 1000, seen
    assert max(seen['loop']) > 1000, seen


def _rows():
    rows = []
    for c in ('pid', 'mfaflc'):
        for m in ('450.0', '550.0'):
            for seed in range(3):
                row = {'controller': c, 'road': 'random', 'seed': str(seed),
                       'plant_node.sprung_mass': m, 'plant_node.unsprung_mass': '30.0',
                       'status': 'ok'}
                for k in sweep_report.COMFORT + sweep_report.SAFETY:
                    row[k] = repr(0.1 + 0.01 * seed + (c == 'pid') * 0.05)
                rows.append(row)
    return rows


def _write_csv(path, rows):
    import csv
    with path.open('w', newline='') as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_figure_process_draws_the_figures_of_write_figures(tmp_path):
    rows = _rows()
    _write_csv(tmp_path / 'results.csv', rows)
    with sweep_report.FigureProcess() as drawer:
        got = drawer.write(tmp_path / 'results.csv', tmp_path / 'child', rows)
    here = sweep_report.write_figures(rows, tmp_path / 'here')
    assert [p.name for p in got] == [p.name for p in here] and len(got) == 3
    # each group drawn by a process of its own: the child and a fork of it, not this one
    pids = [drawer.drawn_by[tuple(g)] for g in sweep_report.SPLIT]
    assert len(set(pids)) == len(pids) and os.getpid() not in pids
    for p, q in zip(got, here):   # drawn in the child's forks: the same pixels and bytes
        assert p.parent == tmp_path / 'child' and p.stat().st_size > 5000
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert p.read_bytes() == q.read_bytes(), p.name


def test_figure_process_that_fails_draws_here_instead(tmp_path, monkeypatch):
    rows = _rows()
    monkeypatch.setattr(figure_child, 'CHILD', 'import sys; sys.exit(3)')
    with sweep_report.FigureProcess() as drawer:
        got = drawer.write(tmp_path / 'missing.csv', tmp_path / 'figs', rows)
    assert len(got) == 3 and all(p.is_file() for p in got)


def test_leaving_the_figure_process_unused_ends_it():
    with sweep_report.FigureProcess() as drawer:
        proc = drawer._proc
        assert proc.poll() is None
    assert proc.poll() is not None


def test_a_figure_child_never_asked_draws_nothing_and_ends(tmp_path):
    """stdin closed without a request (a study that ended without results) ends the figure
    child, with nothing written."""
    import subprocess
    import sys
    done = subprocess.run([sys.executable, '-c', figure_child.CHILD], input='',
                          capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env=figure_child.child_env())
    assert done.returncode == 0, done.stderr[-500:]
    assert done.stdout == '' and list(tmp_path.iterdir()) == []


def test_one_failing_child_is_redrawn_here(tmp_path):
    rows = _rows()
    _write_csv(tmp_path / 'results.csv', rows)
    with sweep_report.FigureProcess() as drawer:
        drawer._proc.kill()
        got = drawer.write(tmp_path / 'results.csv', tmp_path / 'figs', rows)
    assert [p.name for p in got] == ['distributions_comfort.png', 'distributions_safety.png',
                                     'worst_tyre_load_mass_grid.png']
    assert all(p.is_file() for p in got)


@pytest.mark.skipif(not os.path.isdir('/proc/self/task'), reason='needs /proc')
def test_the_figure_child_is_one_thread_when_it_forks():
    """`sweep_figures.child_env`: with matplotlib (and numpy's BLAS) imported, the child runs
    one thread, so its forks copy a whole process (without the setting, this venv's OpenBLAS
    starts a pool of one thread per core when numpy loads)."""
    import subprocess
    import sys
    head = figure_child.CHILD.split('line = sys.stdin.readline()')[0]
    code = head + "print(len(os.listdir('/proc/self/task')))"
    one = subprocess.run([sys.executable, '-c', code], env=figure_child.child_env(),
                         capture_output=True, text=True, timeout=120)
    assert one.stdout.split() == ['1'], one.stderr[-500:]
