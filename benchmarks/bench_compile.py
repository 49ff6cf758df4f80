"""The first command after an install or a kernel change: compile time with an empty kernel cache.

    python benchmarks/bench_compile.py [--against 173db15] [--pairs 2] [--controller pid]

Runs ``halfcar run --controller pid --road sine --duration 1 --no-bag`` in a child process
with an empty ``NUMBA_CACHE_DIR`` (every kernel of the closed loop compiled: `run_block`
carries all controllers, so the controller does not change what is compiled), then once
more with the cache it filled.  With ``--against REV`` the same command of that commit in a
worktree, alternately, in the same minutes.  Printed: wall and CPU seconds of each cold
command, the warm one, the ratio this tree / REV, and the CPU time stolen meanwhile.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from bench_runpath import steal_s
from old_commit import HALFCAR, ROOT, env_for, user_env, worktree


def one(tree: Path, cache: str, controller: str) -> tuple[float, float]:
    """(wall s, CPU s) of one ``halfcar run`` of `tree` with kernel cache `cache`."""
    env = env_for(tree) if tree != ROOT else user_env()
    env['NUMBA_CACHE_DIR'] = cache
    with tempfile.TemporaryDirectory() as out:
        cmd = [*HALFCAR, 'run', '--controller', controller, '--road', 'sine', '--duration', '1',
               '--no-bag', '--quiet', '--out', out]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run(cmd, env=env, cwd=tree, stdout=subprocess.DEVNULL, check=True)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def cold(tree: Path, controller: str) -> tuple[float, float, float]:
    """(cold wall, cold CPU, warm wall) of `tree`'s command, with a cache of its own."""
    with tempfile.TemporaryDirectory(prefix='halfcar_cold_') as cache:
        wall, cpu = one(tree, cache, controller)
        warm, _ = one(tree, cache, controller)
    return wall, cpu, warm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--against', default=None, help='an older commit, run alternately')
    ap.add_argument('--pairs', type=int, default=2)
    ap.add_argument('--controller', default='pid')
    args = ap.parse_args(argv)
    steal = steal_s()
    rows: dict[str, list] = {'this tree': []}
    if args.against:
        rows[args.against] = []
        with worktree(args.against) as old:
            for _ in range(args.pairs):
                rows['this tree'].append(cold(ROOT, args.controller))
                rows[args.against].append(cold(old, args.controller))
    else:
        for _ in range(args.pairs):
            rows['this tree'].append(cold(ROOT, args.controller))
    print(f'`halfcar run --controller {args.controller}` with an empty kernel cache '
          f'({args.pairs} each, os.cpu_count() = {os.cpu_count()}):')
    for name, runs in rows.items():
        walls = ', '.join(f'{w:.1f}' for w, _, _ in runs)
        print(f'  {name}: cold wall {walls} s (median {statistics.median(r[0] for r in runs):.1f}),'
              f' CPU median {statistics.median(r[1] for r in runs):.1f} s, then warm '
              f'{statistics.median(r[2] for r in runs):.1f} s')
    if args.against:
        ratio = (statistics.median(r[0] for r in rows['this tree'])
                 / statistics.median(r[0] for r in rows[args.against]))
        print(f'  cold wall, this tree / {args.against}: {ratio:.2f}')
    print(f'  CPU stolen meanwhile {steal_s() - steal:.1f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
