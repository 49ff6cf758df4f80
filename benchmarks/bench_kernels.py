"""The compiled core, each figure a ratio against a baseline measured in the same run.

    python benchmarks/bench_kernels.py [--seconds S] [--repeat R] [--long S] [--skip-cli]

1. Per controller on the random road: real-time factor of the compiled graph (no sink), and
   its ratio against (a) the same source uncompiled (NUMBA_DISABLE_JIT=1, a subprocess, a
   shorter run) and (b) a step-by-step scipy ``solve_ivp`` loop (RK45 per 1 ms step, the
   controller called between steps: what a typical user writes).
2. Per-step costs of the nodes' callbacks (Plant.step, Plant.outputs, MFAFLC update,
   CommandGate, road.sample) in microseconds, median.
3. The whole command ``halfcar run --controller mfaflc --road random --duration D`` (warm
   cache), with and without recording: wall time, real-time factor and peak RSS, D = 10 s
   and --long (600 s); RSS ratio long / short.
Medians of --repeat runs.  Numbers measured on a loaded machine are not final.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from halfcar_bringup.run.graph import measurement, run_graph
from halfcar_bringup.run.spec import RunSpec
from halfcar_plant import jit
from halfcar_plant.model import derivatives

CONTROLLERS = ('passive', 'pid', 'ipid', 'mfaflc')


def graph_rtf(controller: str, seconds: float) -> float:
    road, plant, ctrl = RunSpec.from_sources(controller, 'random', seconds).build()
    t0 = time.perf_counter()
    run_graph(road, plant, ctrl, seconds, None)
    return seconds / (time.perf_counter() - t0)


def uncompiled_rtf(controller: str, seconds: float) -> float:
    code = (f'import sys; sys.path[:0] = {sys.path!r}; import bench_kernels as b; '
            f'print(b.graph_rtf({controller!r}, {seconds!r}))')
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         cwd=os.path.dirname(os.path.abspath(__file__)), check=True)
    return float(res.stdout.split()[-1])


def solve_ivp_rtf(controller: str, seconds: float) -> float:
    from scipy.integrate import solve_ivp

    road, plant, ctrl = RunSpec.from_sources(controller, 'random', seconds).build()
    p, dt = plant.params, plant.dt
    x = np.zeros(8)
    u = np.zeros(2)
    t0 = time.perf_counter()
    for k in range(int(round(seconds / dt))):
        t = k * dt
        z, _ = road.sample(t)
        plant.x, plant.u = x, u
        u = np.clip(ctrl.update(t, measurement(plant.outputs(z)), dt), -2500.0, 2500.0)
        w = np.concatenate([u, z])
        x = solve_ivp(lambda tt, xx: derivatives(tt, xx, w, p), (t, t + dt), x,
                      rtol=1e-8, atol=1e-10).y[:, -1]
    return seconds / (time.perf_counter() - t0)


def per_step_us(repeat: int) -> dict:
    road, plant, ctrl = RunSpec.from_sources('mfaflc', 'random', 10.0).build()
    from halfcar_plant.plant import CommandGate

    gate = CommandGate(2500.0, 0.02)
    z, _ = road.sample(0.0)
    out = plant.outputs(z)
    meas = measurement(out)
    u = np.array([10.0, -10.0])
    calls = {
        'Plant.step': lambda: plant.step(u, z),
        'Plant.outputs': lambda: plant.outputs(z),
        'MFAFLC.update': lambda: ctrl.update(0.0, meas, 1e-3),
        'CommandGate.accept+command': lambda: (gate.accept(u, 0.0), gate.command(0.0)),
        'RandomRoad.sample': lambda: road.sample(plant.t),
    }
    res = {}
    for name, fn in calls.items():
        fn()
        samples = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(2000):
                fn()
            samples.append((time.perf_counter() - t0) / 2000 * 1e6)
        res[name] = statistics.median(samples)
    return res


def _measured(cmd) -> tuple[float, float]:
    """Wall time [s] and peak RSS [MB] of one process running `cmd`."""
    code = ('import resource, subprocess, sys, time; t = time.perf_counter(); '
            f'subprocess.run({cmd!r}, check=True, stdout=subprocess.DEVNULL); '
            'print(time.perf_counter() - t, '
            'resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    wall, rss = res.stdout.split()
    return float(wall), float(rss)


def cli_run(duration: float, bag: bool, metrics: bool = False):
    """``halfcar run`` (and, with a bag and `metrics`, ``halfcar metrics`` of it): (wall, RSS)."""
    exe = os.path.join(os.path.dirname(sys.executable), 'halfcar')
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [exe, 'run', '--controller', 'mfaflc', '--road', 'random', '--duration',
               str(duration), '--out', tmp, '--quiet'] + ([] if bag else ['--no-bag'])
        run = _measured(cmd)
        if not metrics:
            return run
        return run, _measured([exe, 'metrics', os.path.join(tmp, 'mfaflc_random')])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--long', type=float, default=600.0)
    ap.add_argument('--skip-cli', action='store_true')
    args = ap.parse_args()
    print(f'kernels: {jit.status()}')
    graph_rtf('mfaflc', 0.1)   # load the cache
    for c in CONTROLLERS:
        fast = statistics.median(graph_rtf(c, args.seconds) for _ in range(args.repeat))
        slow = statistics.median(uncompiled_rtf(c, 1.0) for _ in range(args.repeat))
        ivp = statistics.median(solve_ivp_rtf(c, 0.5) for _ in range(args.repeat))
        print(f'{c:8s} compiled {fast:8.1f}x real time | {fast / slow:6.1f}x the uncompiled '
              f'source ({slow:.2f}x) | {fast / ivp:7.1f}x a solve_ivp step loop ({ivp:.2f}x)')
    for name, us in per_step_us(args.repeat).items():
        print(f'per call  {name:28s} {us:6.2f} us (median)')
    if args.skip_cli:
        return
    cli_run(1.0, False)   # warm cache
    table, meas = {}, {}
    for duration in (10.0, args.long):
        for bag in (True, False):
            runs = [cli_run(duration, bag, metrics=bag)
                    for _ in range(max(1, args.repeat if duration <= 10 else 1))]
            if bag:
                meas[duration] = (statistics.median(r[1][0] for r in runs),
                                  max(r[1][1] for r in runs))
                runs = [r[0] for r in runs]
            wall = statistics.median(r[0] for r in runs)
            rss = max(r[1] for r in runs)
            table[(duration, bag)] = (wall, rss)
            print(f'halfcar run mfaflc random {duration:5.0f} s {"bag   " if bag else "no bag"}: '
                  f'{wall:6.2f} s wall = {duration / wall:6.1f}x real time, peak RSS {rss:6.1f} MB')
        print(f'halfcar metrics of the {duration:5.0f} s bag: {meas[duration][0]:6.2f} s wall, '
              f'peak RSS {meas[duration][1]:6.1f} MB')
    for bag in (True, False):
        r = table[(args.long, bag)][1] / table[(10.0, bag)][1]
        print(f'peak RSS {args.long:.0f} s / 10 s ({"bag" if bag else "no bag"}): {r:.3f}')
    print(f'halfcar metrics peak RSS {args.long:.0f} s bag / 10 s bag: '
          f'{meas[args.long][1] / meas[10.0][1]:.3f}')
    print(json.dumps({f'{d:g}s_{"bag" if b else "nobag"}': v for (d, b), v in table.items()}))


if __name__ == '__main__':
    main()
