"""`halfcar suite` end to end: wall, CPU and peak RSS of the whole command, against a serial loop.

    python benchmarks/bench_suite.py [--controllers passive pid ipid mfaflc] [--serial 24]
                                     [--family F ...] [--repeat 1]

Figure: the wall time of ``halfcar suite`` for the paper's four controllers on every case
(start-up, executor, runs, suite.csv, leaderboard, figures, report), with the CPU time of the
command (user + system of the child) and its peak RSS; the CPU time stolen by the hypervisor
during the command (``/proc/stat``) beside it.  Baseline, measured in the same run: an evenly
spread sample of the same (controller, case) runs one by one through `studies.suite.run_case`
in this process (`--serial` of them, after a warm-up run of each controller), in
vehicle-steps per second; the ratio says what the suite's executor (and batching) buys over a
user's plain loop.  Target (issue 17): <= 60 s wall on this 2-core machine.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PAPER = ('passive', 'pid', 'ipid', 'mfaflc')


def steal_ticks() -> int:
    """Steal ticks of all CPUs so far (/proc/stat; 0 where there is none)."""
    try:
        with open('/proc/stat') as f:
            fields = f.readline().split()
        return int(fields[8])
    except (OSError, IndexError, ValueError):
        return 0


def timed_suite(controllers, families) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, '-m', 'halfcar_bringup.cli', 'suite', '--controllers',
                *controllers, '--out', str(Path(tmp) / 'suite'), '--quiet']
        for f in families or ():
            argv += ['--family', f]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        s0 = steal_ticks()
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        steal = (steal_ticks() - s0) / os.sysconf('SC_CLK_TCK')
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        with open(Path(tmp) / 'suite' / 'suite.csv') as f:
            rows = list(csv.DictReader(f))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {'wall': wall, 'cpu': cpu, 'rss_mb': after.ru_maxrss / 1024, 'steal': steal,
            'runs': len(rows), 'steps': suite_steps(controllers, families)}


def suite_steps(controllers, families) -> int:
    """Vehicle-steps of the suite's runs: each case's duration at 1 kHz, per controller."""
    from halfcar_bringup.studies.suite_cases import load_suite

    cases = load_suite().select(families)
    return len(controllers) * sum(int(round(c.duration * 1000)) for c in cases)


def serial_rate(controllers, families, count: int) -> float:
    """Vehicle-steps per second of `count` (controller, case) runs one by one in this process."""
    from halfcar_bringup.studies.suite import run_case
    from halfcar_bringup.studies.suite_cases import load_suite

    suite = load_suite()
    cases = suite.select(families)
    pairs = [(c, case) for c in controllers for case in cases]
    picked = pairs[::max(1, len(pairs) // count)][:count]
    for c in controllers:
        run_case(suite.case('paper_bump'), c)       # warm: each controller's kernels loaded
    steps = 0
    t0 = time.perf_counter()
    for c, case in picked:
        run_case(case, c)
        steps += int(round(case.duration * 1000))
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--controllers', nargs='+', default=list(PAPER))
    ap.add_argument('--family', action='append')
    ap.add_argument('--serial', type=int, default=24)
    ap.add_argument('--repeat', type=int, default=1)
    args = ap.parse_args()
    print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
    base = serial_rate(args.controllers, args.family, args.serial)
    print(f'baseline: a serial loop of {args.serial} runs in this process: {base:.3g} '
          'vehicle-steps/s')
    for _ in range(args.repeat):
        r = timed_suite(args.controllers, args.family)
        rate = r['steps'] / r['wall']
        print(f'halfcar suite ({", ".join(args.controllers)}): {r["runs"]} runs, '
              f'{r["steps"] / 1e6:.1f}e6 vehicle-steps in {r["wall"]:.1f} s wall, '
              f'{r["cpu"]:.1f} s CPU, peak RSS {r["rss_mb"]:.0f} MB, steal {r["steal"]:.1f} s; '
              f'{rate:.3g} vehicle-steps/s = {rate / base:.2f}x the serial loop; '
              f'target <= 60 s wall: {"met" if r["wall"] <= 60 else "NOT met"}')


if __name__ == '__main__':
    main()
