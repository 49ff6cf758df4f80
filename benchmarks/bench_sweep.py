"""`halfcar sweep` end to end, in vehicle-steps per second, against a serial loop of the same runs.

    python benchmarks/bench_sweep.py [--seeds 1:50] [--duration 10] [--repeat 1] [--serial 40]

The study is issue 9's: 2 controllers (pid, mfaflc) x 3 sprung masses x 2 unsprung masses
x 2 speeds x the seeds, random road, metrics only.  Figure: vehicle-steps per second over
the whole command (``time halfcar sweep ...``: start-up, executor threads, runs, results,
summary and figures), median of `--repeat` commands.  Baseline, measured in the same run:
the same points one by one through `run.runner.run` in this process (`--serial` of them,
evenly spread over the study, after one warm-up run of each controller), i.e. what a user's
plain loop over the study costs per vehicle-step.  Target (issue 9): >= 1e6 vehicle-steps/s
on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GRID = ('plant_node.sprung_mass=450,500,550', 'plant_node.unsprung_mass=27,33',
        'road_node.speed=5,10')
CONTROLLERS = ('pid', 'mfaflc')


def sweep_command(out: Path, seeds: str, duration: float) -> list[str]:
    argv = [sys.executable, '-m', 'halfcar_bringup.cli', 'sweep', '--controllers', *CONTROLLERS,
            '--road', 'random', '--seeds', seeds, '--duration', repr(duration),
            '--out', str(out), '--quiet']
    for g in GRID:
        argv += ['--grid', g]
    return argv


def timed_sweep(seeds: str, duration: float) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run(sweep_command(Path(tmp) / 'study', seeds, duration), check=True,
                       stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def serial_rate(seeds: str, duration: float, count: int) -> float:
    """Vehicle-steps per second of `count` study points run one by one in this process."""
    from halfcar_bringup.studies import sweep
    from halfcar_bringup.run.runner import run

    study = sweep.Study(CONTROLLERS, 'random', sweep.parse_grid(GRID), sweep.parse_seeds(seeds),
                        duration)
    points = list(study.points())
    picked = points[::max(1, len(points) // count)][:count]
    for c in CONTROLLERS:   # warm: the kernels' cache loaded once per controller
        run(study.spec(next(p for p in points if p.controller == c)))
    steps = 0
    t0 = time.perf_counter()
    for p in picked:
        metrics = run(study.spec(p)).metrics
        steps += metrics['samples']
    return steps / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', default='1:50')
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--serial', type=int, default=40, help='points in the serial baseline')
    args = ap.parse_args(argv)
    a, _, b = args.seeds.partition(':')
    runs = len(CONTROLLERS) * 12 * (int(b or a) - int(a) + 1)
    steps = runs * round(args.duration * 1000)
    timed_sweep('1', 0.01)   # warm the kernels' disk cache (a compile after a change)
    walls = [timed_sweep(args.seeds, args.duration) for _ in range(args.repeat)]
    wall = statistics.median(walls)
    serial = serial_rate(args.seeds, args.duration, args.serial)
    rate = steps / wall
    print(f'cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}')
    print(f'halfcar sweep, {runs} runs x {args.duration:g} s: {wall:.1f} s wall '
          f'(median of {len(walls)}: {", ".join(f"{w:.1f}" for w in walls)}), '
          f'{rate:.3g} vehicle-steps/s')
    print(f'serial loop of run ({args.serial} points): {serial:.3g} vehicle-steps/s')
    print(f'ratio sweep / serial: {rate / serial:.2f}; target 1e6 vehicle-steps/s: '
          f'{rate / 1e6:.2f} of it')
    return 0


if __name__ == '__main__':
    sys.exit(main())
