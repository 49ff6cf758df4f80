"""`halfcar sweep` end to end, in vehicle-steps per second, against an older commit's sweep and a
serial loop of the same runs.

    python benchmarks/bench_sweep.py [--seeds 1:50] [--duration 10] [--repeat 1] [--serial 40]
        [--against REV]

The study is issue 9's: 2 controllers (pid, mfaflc) x 3 sprung masses x 2 unsprung masses
x 2 speeds x the seeds, random road, metrics only.  Figure: vehicle-steps per second over
the whole command (``time halfcar sweep ...``: start-up, executor threads, runs, results,
summary and figures), median of `--repeat` commands.  Baseline, measured in the same run:
the same points one by one through `run.runner.run` in this process (`--serial` of them,
evenly spread over the study, after one warm-up run of each controller), i.e. what a user's
plain loop over the study costs per vehicle-step.  Target (issue 9): >= 1e6 vehicle-steps/s
on a 2-core machine.  With `--against REV` (issue 20) the same command of commit REV, checked out
beside this tree (`old_commit`), runs alternately with this one, `--repeat` times each; printed:
both medians, the ratio, and the CPU time the hypervisor stole meanwhile (/proc/stat).  Target
(issue 20): >= 5e6 vehicle-steps/s.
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

from bench_runpath import steal_s
from old_commit import ROOT, env_for, user_env, worktree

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


def timed_sweep(seeds: str, duration: float, tree: Path = ROOT) -> float:
    """Wall time [s] of the whole command (`timed_sweep_cpu` for its CPU time too)."""
    return timed_sweep_cpu(seeds, duration, tree)[0]


def timed_sweep_cpu(seeds: str, duration: float, tree: Path = ROOT) -> tuple[float, float]:
    """(wall s, CPU s of the command and its children) of one whole sweep command."""
    env = user_env() if tree == ROOT else env_for(tree)   # both with their bytecode caches
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.Popen(sweep_command(Path(tmp) / 'study', seeds, duration),
                                stdout=subprocess.DEVNULL, env=env, cwd=tree)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f'{tree}: the sweep exited {os.waitstatus_to_exitcode(status)}')
        return wall, usage.ru_utime + usage.ru_stime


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
    ap.add_argument('--against', default=None, help='an older commit whose sweep runs alternately')
    args = ap.parse_args(argv)
    if args.against:
        return against(args)
    a, _, b = args.seeds.partition(':')
    runs = len(CONTROLLERS) * 12 * (int(b or a) - int(a) + 1)
    steps = runs * round(args.duration * 1000)
    timed_sweep('1', 0.01)   # warm the kernels' disk cache (a compile after a change)
    steal = steal_s()
    walls = [timed_sweep(args.seeds, args.duration) for _ in range(args.repeat)]
    wall = statistics.median(walls)
    serial = serial_rate(args.seeds, args.duration, args.serial) if args.serial > 0 else None
    rate = steps / wall
    print(f'cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}')
    print(f'halfcar sweep, {runs} runs x {args.duration:g} s: {wall:.1f} s wall '
          f'(median of {len(walls)}: {", ".join(f"{w:.1f}" for w in walls)}), '
          f'{rate:.3g} vehicle-steps/s')
    if serial is not None:   # --serial 0: no serial baseline
        print(f'serial loop of run ({args.serial} points): {serial:.3g} vehicle-steps/s')
        print(f'ratio sweep / serial: {rate / serial:.2f}')
    print(f'targets: 1e6 vehicle-steps/s (issue 9) {rate / 1e6:.2f} of it, '
          f'5e6 (issue 20) {rate / 5e6:.2f} of it; steal {steal_s() - steal:.2f} s')
    return 0


def against(args) -> int:
    """This tree's sweep and REV's, alternately, `--repeat` times each; ratio and steal."""
    a, _, b = args.seeds.partition(':')
    steps = len(CONTROLLERS) * 12 * (int(b or a) - int(a) + 1) * round(args.duration * 1000)
    with worktree(args.against) as old:
        sides = {'old': old, 'new': ROOT}
        for tree in sides.values():
            timed_sweep('1', 0.01, tree)   # each side's kernels compiled or loaded once
        walls = {name: [] for name in sides}
        steal = steal_s()
        for _ in range(args.repeat):
            for name, tree in sides.items():
                walls[name].append(timed_sweep_cpu(args.seeds, args.duration, tree))
        steal = steal_s() - steal
    print(f'cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}')
    med, cpu = {}, {}
    for name, runs in walls.items():
        w, c = zip(*runs)
        med[name], cpu[name] = statistics.median(w), statistics.median(c)
        print(f'  {name}: {med[name]:.2f} s wall (median of {len(w)}: '
              f'{", ".join(f"{x:.2f}" for x in w)}), {steps / med[name]:.3g} vehicle-steps/s; '
              f'CPU {cpu[name]:.2f} s ({steps / cpu[name]:.3g} vehicle-steps per CPU second)')
    print(f'  ratio new / old: wall {med["new"] / med["old"]:.3f}, CPU '
          f'{cpu["new"] / cpu["old"]:.3f}; new: {steps / med["new"] / 5e6:.2f} of the 5e6 '
          f'target; CPU stolen by the hypervisor meanwhile {steal:.2f} s (both cores), '
          f'against {args.against}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
