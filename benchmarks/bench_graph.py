"""Speed and memory of the embedded graph, each as a ratio against a baseline of the same run.

    python benchmarks/bench_graph.py [--seconds S] [--long S] [--repeat R] [--commands-only]

- whole commands (issue 8's targets), warm kernel cache, median of --repeat processes:
  ``halfcar run --controller mfaflc --road random --duration 600 --no-bag``, the same recorded,
  and ``halfcar run --controller passive --road random --duration 600`` recorded: wall time,
  x real time, CPU (user + sys, both threads) and peak RSS of the process; baseline: the same
  controller's loop uncompiled (NUMBA_DISABLE_JIT=1, a subprocess, 1 s), measured in the same
  run.
- real-time factor: simulated seconds per wall second, per controller, recording to a bag;
  baseline: the plant alone stepping the same number of steps (what no controller and no
  recording would cost).
- recording overhead: the graph with a bag recorder against the same graph with no recorder.
- memory: peak traced allocation of a recorded run 4x longer against a short one (flat = 1.0).
- batch: vehicle-steps per second with N vehicles in one vectorised loop against N = 1.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from halfcar_bags.writer import BagRecorder
from halfcar_bringup.run.presets import VEHICLE_GRID
from halfcar_bringup.run.runner import run
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.run.graph import run_graph
from halfcar_controller import registry


class Null:
    def record(self, *args):
        pass


def timed_run(controller: str, seconds: float, recorder_factory=None) -> float:
    road, plant, ctrl = RunSpec.from_sources(controller, 'sine', seconds).build()
    with tempfile.TemporaryDirectory() as tmp:
        rec = recorder_factory(Path(tmp) / 'bag') if recorder_factory else None
        t0 = time.perf_counter()
        if rec is None:
            run_graph(road, plant, ctrl, seconds, None)
        else:
            with rec:
                run_graph(road, plant, ctrl, seconds, rec)
        return time.perf_counter() - t0


def plant_only(seconds: float) -> float:
    _, plant, _ = RunSpec.from_sources('passive', 'sine', seconds).build()
    u, z = np.zeros(2), np.zeros(2)
    t0 = time.perf_counter()
    for _ in range(int(round(seconds * 1000))):
        plant.outputs(z)
        plant.step(u, z)
    return time.perf_counter() - t0


def peak_memory(seconds: float) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        road, plant, ctrl = RunSpec.from_sources('mfaflc', 'random', seconds).build()
        tracemalloc.start()
        with BagRecorder(Path(tmp) / 'bag') as rec:
            run_graph(road, plant, ctrl, seconds, rec)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


COMMANDS = (('mfaflc', False), ('mfaflc', True), ('passive', True))
"""(controller, recorded) of the whole commands timed."""


def whole_command(controller: str, duration: float, bag: bool, out: str) -> tuple:
    """One ``halfcar run`` process: (wall [s], CPU user + sys [s], peak RSS [MB])."""
    exe = os.path.join(os.path.dirname(sys.executable), 'halfcar')
    cmd = [exe, 'run', '--controller', controller, '--road', 'random', '--duration',
           str(duration), '--out', out, '--quiet', '--force'] + ([] if bag else ['--no-bag'])
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f'{" ".join(cmd)} failed with status {proc.returncode}')
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def whole_commands(duration: float, repeat: int) -> None:
    """Print issue 8's whole-command figures and the uncompiled reference of the same run."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_kernels import uncompiled_rtf

    with tempfile.TemporaryDirectory() as out:
        whole_command('mfaflc', 1.0, True, out)   # a warm kernel cache, as the target says
        slow = {c: statistics.median(uncompiled_rtf(c, 1.0) for _ in range(repeat))
                for c in sorted({c for c, _ in COMMANDS})}
        for c, rtf in slow.items():
            print(f'baseline: the {c} graph uncompiled (NUMBA_DISABLE_JIT=1, 1 s, no sink): '
                  f'{rtf:.2f}x real time')
        for controller, bag in COMMANDS:
            runs = [whole_command(controller, duration, bag, out) for _ in range(repeat)]
            wall, cpu, rss = (statistics.median(r[i] for r in runs) for i in range(3))
            what = f'halfcar run --controller {controller} --road random --duration {duration:g}'
            rtf = duration / wall
            print(f'{what + ("" if bag else " --no-bag"):78s} {wall:6.2f} s wall = '
                  f'{rtf:6.1f}x real time ({rtf / slow[controller]:6.1f}x the uncompiled loop)'
                  f'; CPU {cpu:5.2f} s; peak RSS {rss:5.0f} MB')
    load = os.getloadavg()
    print(f'load average during the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} '
          f'({os.cpu_count()} cores)')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=5.0, help='simulated seconds per run')
    ap.add_argument('--long', type=float, default=600.0,
                    help='simulated seconds of the whole commands')
    ap.add_argument('--repeat', type=int, default=3, help='processes per whole command')
    ap.add_argument('--commands-only', action='store_true',
                    help='only the whole commands (not the in-process figures below)')
    args = ap.parse_args()
    whole_commands(args.long, args.repeat)
    if args.commands_only:
        return
    s = args.seconds

    base = plant_only(s)
    print(f'baseline plant-only loop: {s / base:7.1f} x real time ({base / s * 1e3:.1f} µs/step)')
    for name in registry.CONTROLLERS:
        bare = timed_run(name, s)
        rec = timed_run(name, s, BagRecorder)
        print(f'{name:8s} recorded: {s / rec:6.1f} x real time ({rec / s * 1e3:6.1f} µs/step); '
              f'cost vs plant-only {rec / base:4.2f}; recording overhead {rec / bare:4.2f}')

    short, long_ = peak_memory(s), peak_memory(4 * s)
    print(f'memory: peak {short / 1e6:.2f} MB for {s:g} s, {long_ / 1e6:.2f} MB for {4 * s:g} s; '
          f'ratio {long_ / short:.2f} (flat = 1.00)')

    for n in (1, len(VEHICLE_GRID) * 50):
        vehicles = [VEHICLE_GRID[i % len(VEHICLE_GRID)] for i in range(n)]
        t0 = time.perf_counter()
        for v in vehicles:
            run(RunSpec.from_sources('mfaflc', 'sine', min(s, 2.0), plant=v))
        wall = time.perf_counter() - t0
        rate = n * min(s, 2.0) * 1000 / wall
        if n == 1:
            single = rate
        print(f'batch N={n:4d}: {rate:10.0f} vehicle-steps/s; ratio to N=1 {rate / single:6.1f}')


if __name__ == '__main__':
    main()
