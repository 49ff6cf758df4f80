"""The whole ``halfcar run`` command against the same command of an older commit, alternately.

    python benchmarks/bench_runpath.py [--against REV] [--pairs N] [--duration S]
        [--controller C] [--road R]

Issue 16's target: the one run path (`RunSpec.from_sources` -> `run`) costs a
recorded 600 s MFAFLC run no more than 5 % of wall time against the commit
before the redesign.  The older commit is checked out in a temporary git
worktree and run with this interpreter (its packages first on PYTHONPATH);
both commands warm their numba caches once, then run alternately `--pairs`
times (old, new, old, new, ...), so a change of the machine's speed in the
minute hits both.  Printed: each side's median wall time, CPU and peak RSS,
the ratio new / old, and the CPU time the hypervisor stole meanwhile.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from old_commit import BEFORE_REDESIGN, HALFCAR, ROOT, env_for, worktree


def steal_s() -> float:
    """CPU time [s] stolen by the hypervisor so far, all cores (``/proc/stat``)."""
    try:
        fields = open('/proc/stat').readline().split()
        return int(fields[8]) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return float('nan')


def one(tree: Path, out: Path, args) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS MB) of one whole command in a child process (its own rusage)."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [*HALFCAR, 'run', '--controller', args.controller,
           '--road', args.road, '--duration', str(args.duration), '--out', str(out), '--quiet']
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env_for(tree), cwd=tree, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f'{tree}: {" ".join(cmd)} exited {proc.returncode}')
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--against', default=BEFORE_REDESIGN, help='the older commit')
    ap.add_argument('--pairs', type=int, default=5)
    ap.add_argument('--duration', type=float, default=600.0)
    ap.add_argument('--controller', default='mfaflc')
    ap.add_argument('--road', default='random')
    args = ap.parse_args()
    with worktree(args.against) as old, tempfile.TemporaryDirectory() as tmp:
        sides = {'old': old, 'new': ROOT}
        for name, tree in sides.items():   # compile or load each side's kernels once
            one(tree, Path(tmp) / f'warm_{name}', args)
        times = {name: [] for name in sides}
        steal = steal_s()
        for i in range(args.pairs):   # each side first in every other pair: no order bias
            for name, tree in (sides.items() if i % 2 == 0 else reversed(sides.items())):
                times[name].append(one(tree, Path(tmp) / name, args))
        steal = steal_s() - steal
    what = (f'halfcar run --controller {args.controller} --road {args.road} '
            f'--duration {args.duration:g} (recorded)')
    print(f'{what}, {args.pairs} alternating pairs against {args.against}:')
    med = {}
    for name, runs in times.items():
        walls, cpus, rss = zip(*runs)
        med[name] = statistics.median(walls)
        print(f'  {name}: wall median {med[name]:.3f} s (min {min(walls):.3f}, max '
              f'{max(walls):.3f}), CPU {statistics.median(cpus):.3f} s, peak RSS '
              f'{max(rss):.0f} MB')
    ratio = med['new'] / med['old']
    print(f'  ratio new / old: {ratio:.3f} (target <= 1.05); CPU stolen by the hypervisor '
          f'meanwhile {steal:.2f} s (both cores)')


if __name__ == '__main__':
    main()
