"""`MetricsAccumulator` on the blocks of one long run, this tree against an older commit.

    python benchmarks/bench_metrics.py [--against REV] [--seconds 600] [--block 1000]

The run (MFAFLC, the random preset, `--seconds` long) is simulated once by this
tree and its record rows saved; each tree then feeds the same rows, as the
graph hands them over (`RunData.from_record` views of `--block` rows), to its
own accumulator (``samples`` known, as every run gives it), CPU time (the
process's: a shared machine's waits do not count), best of `--repeats`, the
trees alternating `--rounds` times.  Printed: each tree's best per round and
the ratio this / older of the best times (issue 17 asked
for the ISO 2631 dose, road-holding and effort keys at under 1.5x the old
cost).  On a loaded machine the trees' times scatter by tens of per cent, so
the same process also times the one compiled pass alone on the same blocks
(`window_pass.WindowStats`: the Wk and We filters, the dose statistics, the running
peaks) against the whole accumulator, so its share (the rest: the FFT peaks, the
keys, the Python per block) reads without the scatter between processes.  The
dose statistics of issue 17 share that pass with the others since issue 20, so
their own cost is no longer separable in one process: the ratio between the trees
is the measure.  Only the accumulator is timed, not the simulation.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_bringup.metrics.compute import WE_PARAMS, WK_PARAMS
from halfcar_bringup.metrics.weighting import WkFilter
from halfcar_bringup.metrics.window_pass import WindowStats
from halfcar_bringup.run import runner
from halfcar_bringup.run.runner import Sinks
from halfcar_bringup.run.spec import RunSpec
from halfcar_plant.model import VehicleParams
from halfcar_plant.rundata import RunData, record_rows
from old_commit import env_for, worktree

TIMER = '''
import json, sys, time
import numpy as np
from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_plant.model import VehicleParams
from halfcar_plant.rundata import RunData
rows = np.load(sys.argv[1], mmap_mode=None)
block, repeats = int(sys.argv[2]), int(sys.argv[3])
blocks = [RunData.from_record(rows[i:i + block], copy=False) for i in range(0, len(rows), block)]
def once(parts, n):
    acc = MetricsAccumulator(VehicleParams(), 1e-3, samples=n)
    t = time.process_time()   # CPU time: waiting for a busy core does not count
    for b in parts:
        acc.write_block(b)
    acc.result()
    return time.process_time() - t, len(acc.result())
once(blocks[:3], 3 * block)   # compile or load the kernels
times = [once(blocks, len(rows)) for _ in range(repeats)]
print(json.dumps({'best': min(t for t, _ in times), 'keys': times[0][1]}))
'''


def _time(env, rows: Path, block: int, repeats: int) -> dict:
    out = subprocess.run([sys.executable, '-c', TIMER, str(rows), str(block), str(repeats)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def _new_parts_share(rows: np.ndarray, block: int, repeats: int) -> tuple[float, float]:
    """Best CPU times of the whole accumulator and of its one pass on the same blocks."""
    blocks = [RunData.from_record(rows[i:i + block], copy=False)
              for i in range(0, len(rows), block)]

    def whole():
        acc = MetricsAccumulator(VehicleParams(), 1e-3, samples=len(rows))
        t = time.process_time()
        for b in blocks:
            acc.write_block(b)
        acc.result()
        return time.process_time() - t

    def parts():
        filters = WkFilter(1e-3, WK_PARAMS), WkFilter(1e-3, WE_PARAMS)
        stats = WindowStats(1e-3, VehicleParams().static_tyre_load, 1.0)
        t = time.process_time()
        for b in blocks:
            stats.add(b, np.empty(len(b)), np.empty(len(b)), filters,
                      (np.empty(len(b)), np.empty(len(b))))
        return time.process_time() - t

    times = [(whole(), parts()) for _ in range(repeats + 1)][1:]   # the first compiles
    return min(w for w, _ in times), min(p for _, p in times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--against', default='main', help='older commit (default main)')
    ap.add_argument('--seconds', type=float, default=600.0)
    ap.add_argument('--block', type=int, default=1000)
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--rounds', type=int, default=3)
    a = ap.parse_args()

    data = runner.run(RunSpec.from_sources('mfaflc', 'random', a.seconds),
                      Sinks(keep_data=True)).data
    with tempfile.TemporaryDirectory(prefix='halfcar_bench_metrics_') as tmp:
        rows = Path(tmp) / 'rows.npy'
        np.save(rows, np.ascontiguousarray(record_rows(data)))
        del data
        here = dict(os.environ)   # this tree: its editable installs, its own cache
        with worktree(a.against) as old_tree:
            old = env_for(old_tree)
            best = {'older': [], 'this': []}
            for r in range(a.rounds):
                for name, env in (('older', old), ('this', here)):
                    got = _time(env, rows, a.block, a.repeats)
                    best[name].append(got['best'])
                    print(f'round {r + 1}: {name:5s} {got["best"]:.3f} s '
                          f'({got["keys"]} keys)', flush=True)
        whole, parts = _new_parts_share(np.load(rows), a.block, a.repeats)
    ratio = min(best['this']) / min(best['older'])
    print(f'{a.seconds:g} s run, blocks of {a.block}: this / {a.against} = {ratio:.2f}x '
          f'(best {min(best["this"]):.3f} s against {min(best["older"]):.3f} s)')
    print(f'in one process: the whole accumulator {whole:.3f} s, its one pass {parts:.3f} s '
          f'({parts / whole:.0%})')


if __name__ == '__main__':
    main()
