"""Environment steps per second: `HalfCarEnv` alone and `HalfCarVectorEnv` over N cars.

    python benchmarks/bench_gym.py [--steps 20000] [--cars 1 16 64 256] [--repeat 3]

Each figure is the median of `--repeat` timings of `--steps` calls of ``step`` with a
fixed action (random road, the nominal car, episodes of 20 s so no reset falls inside),
after a warm-up that compiles or loads the kernels.  A vector step counts N car-steps.
Baseline, measured in the same run: the compiled embedded graph (``run`` of the same case,
metrics only), i.e. what the same control steps cost without a Python call per step; the
printed ratios are of this run, not of another machine's.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_gym.env import HalfCarEnv
from halfcar_gym.vector import HalfCarVectorEnv

OPTIONS = {'case': 'random', 'road_seed': 1, 'vehicle': 0}


def single(steps: int) -> float:
    env = HalfCarEnv(cases=('random',))
    env.reset(options=OPTIONS)
    a = np.array([100.0, -100.0])
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return steps / (time.perf_counter() - t0)


def vector(cars: int, steps: int) -> float:
    env = HalfCarVectorEnv(cars, cases=('random',))
    env.reset(seed=1, options=OPTIONS)
    a = np.tile([100.0, -100.0], (cars, 1))
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return cars * steps / (time.perf_counter() - t0)


def graph() -> float:
    spec = RunSpec.from_sources('passive', 'random')
    t0 = time.perf_counter()
    run(spec, Sinks())
    return spec.steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--steps', type=int, default=5000)
    p.add_argument('--cars', type=int, nargs='+', default=[1, 16, 64, 256])
    p.add_argument('--repeat', type=int, default=3)
    a = p.parse_args()
    single(100)
    vector(2, 100)
    graph()
    base = statistics.median(graph() for _ in range(a.repeat))
    one = statistics.median(single(a.steps) for _ in range(a.repeat))
    print(f'embedded graph (baseline): {base:,.0f} steps/s')
    print(f'HalfCarEnv: {one:,.0f} steps/s ({one / base:.3f} x the graph)')
    for n in a.cars:
        v = statistics.median(vector(n, max(50, a.steps // n)) for _ in range(a.repeat))
        print(f'HalfCarVectorEnv N={n}: {v:,.0f} car-steps/s ({v / one:.1f} x HalfCarEnv, '
              f'{v / base:.3f} x the graph)')


if __name__ == '__main__':
    main()
