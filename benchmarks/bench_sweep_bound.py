"""How fast issue 9's sweep could be at best on this machine (issue 20's 5e6 vehicle-steps/s).

    python benchmarks/bench_sweep_bound.py [--cores 2] [--sweep]

A lower bound of the whole command's wall time, from floors measured in the same minutes:

* every vehicle-step integrates the plant: at least the passive step's derived *throughput*
  limit (`bench_batch.limit_ns`: 10 libm sin/cos, 20 divisions, ~305 flops, 280 bytes; the
  batched loop runs at 2.3-2.5x it, bound by the latency of each vehicle's dependent chain);
* every MFAFLC vehicle-step adds at least its fractional sum as MFAFLC computes it
  (`gl_partitioned.pgl_push` of order lambda - 1, 2 corners x L = 1000 taps by blocks, and
  `mfaflc.next_order`, which takes order lambda from it: measured alone; the direct sum of both
  orders, `fractional.gl_push`, it replaced is printed beside it), its 20 Gaussian
  grades' exponentials (`fuzzy.exp_into`, at its throughput) and, when the surface's exponent
  a is not 1, 2 `pow` (libm, independent calls: throughput; the preset's a is 1, so none);
* the process starts at least as slowly as a process that imports numba and calls one cached
  kernel (serial, before any step: the first call sets up numba's typing and target contexts,
  about as long as the import itself), numba's BLAS check answered as the CLI's is
  (`jit.defer_blas_check`: without it the first call imports scipy.linalg, 0.13-0.28 s more).

Nothing else is counted: no PID law, no road, no metrics, no per-run set-up, no results, no
figures, no executor.  A second bound puts the plant at what the batched loop runs it at
(`bench_batch.batched_loop_ns`, passive, across vehicles: 8 of 10,000 steps a call, as a
study's calls are).  The bound is wall >= start-up + (N * plant
+ N_mfaflc * mfaflc) / cores, the best rate N / wall.  With ``--sweep`` the real command
(`bench_sweep`) runs too, and the speed-up each bound allows over it is printed beside the one
5e6 needs: same-run ratios, which hold while this VM's speed moves (its absolute figures moved
1.6x in a day).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from bench_batch import _best, batched_loop_ns, limit_ns
from bench_runpath import steal_s
from bench_sweep import CONTROLLERS, GRID, timed_sweep_cpu
from old_commit import user_env
from halfcar_bringup.run.graph import call_vehicles
from halfcar_bringup.run.runner import STUDY_BLOCK_STEPS
from halfcar_controller.fractional import gl_push
from halfcar_controller.fuzzy import exp_into
from halfcar_controller.gl_partitioned import pgl_push, plan, state_size
from halfcar_controller.mfaflc import next_order, next_order_size

SEEDS, DURATION = '1:50', 10.0
"""Issue 9's sweep (`bench_sweep`'s study): seeds 1 to 50, 10 s runs at 1 kHz."""
_FIRST, _LAST = map(int, SEEDS.split(':'))
RUNS = (len(CONTROLLERS) * (_LAST - _FIRST + 1)
        * math.prod(len(g.split('=')[1].split(',')) for g in GRID))
STEPS = RUNS * int(DURATION * 1000)
"""1,200 runs x 10,000 steps."""
MFAFLC_STEPS = STEPS // len(CONTROLLERS)
"""Half of its runs are MFAFLC (controllers pid and mfaflc)."""
TARGET = 5e6
"""Issue 20's rate for the whole command [vehicle-steps/s]."""
GRADE_EXPS = 20
"""Exponentials of an MFAFLC step: 5 Gaussian grades x 2 inputs x 2 corners, one vector loop
(`fuzzy.exp_into`)."""
def sliding_pows() -> int:
    """pow calls of the study's MFAFLC step: |e|^a of the surface per corner, none when a = 1
    (`mfaflc_step` then takes e itself; the preset's fo_exponent is 1)."""
    from halfcar_bringup.run.spec import RunSpec
    _, _, ctrl = RunSpec.from_sources('mfaflc', 'random', 1.0).build()
    return 0 if ctrl.a == 1.0 else 2


SLIDING_POWS = sliding_pows()
GL_WINDOW = 1000
STUDY_STEPS = STUDY_BLOCK_STEPS
"""Steps of a study's call (its 10 s runs in one block)."""
STUDY_VEHICLES = call_vehicles(STUDY_STEPS)
"""Vehicles of a study's call."""
"""MFAFLC's GL window L at 1 kHz (controllers.yaml)."""


@numba.njit
def _gl_steps(wrev, buf, f, out, n):
    pos = 0
    for i in range(n):
        f[0] = 1e-3 * (i % 17)
        f[1] = -1e-3 * (i % 13)
        pos = gl_push(wrev, buf, pos, f, out)
    return out[0, 0] + out[1, 1]


@numba.njit
def _pgl_steps(p, s, r, f, out, n):
    for i in range(n):
        f[0] = 1e-3 * (i % 17)
        f[1] = -1e-3 * (i % 13)
        pgl_push(p, s, f, out[0:2])   # order lambda - 1 by blocks
        next_order(r, f, out, 1e3, 1e-4)   # order lambda from it
    return out[0] + out[3]


@numba.njit
def _exps(a, out):
    exp_into(a, out)   # the grades' loop at its throughput
    return out[0]


@numba.njit
def _pows(e, a):
    acc = 0.0
    for i in range(e.size):
        acc += abs(e[i]) ** a
    return acc


def mfaflc_floor_ns() -> dict:
    """The MFAFLC shares [ns a vehicle-step] that no loop order removes, measured now."""
    rng = np.random.default_rng(1)
    wrev = rng.normal(size=(2, GL_WINDOW)) * 1e-3
    buf = np.zeros((2, 2 * GL_WINDOW))
    f, out = np.zeros(2), np.zeros((2, 2))
    n = 20_000
    _gl_steps(wrev, buf, f, out, 10)
    direct = _best(lambda: _gl_steps(wrev, buf, f, out, n)) / n * 1e9
    p, s, flat = plan(wrev[:1]), np.zeros(state_size(1, GL_WINDOW)), np.zeros(4)
    r = np.zeros(next_order_size(GL_WINDOW))
    _pgl_steps(p, s, r, f, flat, 10)
    gl = _best(lambda: _pgl_steps(p, s, r, f, flat, n)) / n * 1e9
    d = rng.uniform(-3.0, 3.0, 1 << 16)
    a, ea = -(d * d), np.empty(d.size)
    e = rng.normal(size=1 << 16) * 1e-2
    _exps(a[:8], ea[:8])
    _pows(e[:8], 0.7)
    ex = _best(lambda: _exps(a, ea)) / d.size * 1e9
    pw = _best(lambda: _pows(e, 0.7)) / e.size * 1e9
    parts = {'gl': gl, 'exp': GRADE_EXPS * ex, 'pow': SLIDING_POWS * pw}
    parts['floor'] = sum(parts.values())
    parts.update(exp_ns=ex, pow_ns=pw, gl_direct=direct)
    return parts


_FIRST_CALL = """
import numba
from halfcar_plant.jit import defer_blas_check

defer_blas_check()   # as the CLI's start (a no-op where halfcar_plant.jit already ran it)

@numba.njit(cache=True)
def f(x):
    return x + 1.0

f(1.0)
"""
"""A process's least numba: the import and one call of a cached kernel (the first call sets up
numba's typing and target contexts, ~0.3 s, before any cached machine code runs)."""


def startup_s(repeat: int = 3) -> float:
    """Median wall time [s] of a process that imports numba and calls one cached kernel: what
    a sweep pays before its first step, whatever its kernels."""
    with tempfile.TemporaryDirectory() as tmp:
        script = os.path.join(tmp, 'first_call.py')
        with open(script, 'w') as fh:
            fh.write(_FIRST_CALL)
        env = user_env(NUMBA_CACHE_DIR=os.path.join(tmp, 'cache'))   # as a user's command
        subprocess.run([sys.executable, script], check=True, env=env)   # compiles, caches
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, script], check=True, env=env)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cores', type=int, default=os.cpu_count())
    ap.add_argument('--sweep', action='store_true', help='run the real command too')
    args = ap.parse_args(argv)
    steal = steal_s()
    plant = limit_ns()
    mf = mfaflc_floor_ns()
    loop = batched_loop_ns(STUDY_VEHICLES, STUDY_STEPS)
    start = startup_s()

    def bound(plant_ns):
        cpu = (STEPS * plant_ns + MFAFLC_STEPS * mf['floor']) * 1e-9
        return cpu, start + cpu / args.cores
    print(f'cores: {args.cores}, load average: {os.getloadavg()[0]:.2f}')
    print(f'plant floor: {plant["limit"]:.0f} ns a vehicle-step (the passive scalar limit); the '
          f'batched passive loop ({STUDY_VEHICLES} vehicles x {STUDY_STEPS} steps a call, '
          f'across vehicles): {loop:.0f} ns ({loop / plant["limit"]:.2f}x)')
    print(f'MFAFLC floor: {mf["floor"]:.0f} ns a vehicle-step = GL sum {mf["gl"]:.0f} + '
          f'{GRADE_EXPS} exp {mf["exp"]:.0f} ({mf["exp_ns"]:.1f} ns each) + {SLIDING_POWS} pow '
          f'{mf["pow"]:.0f} ({mf["pow_ns"]:.1f} ns each); the direct GL sum it replaced: '
          f'{mf["gl_direct"]:.0f} ns')
    print(f'start-up floor (import numba, one cached call): {start:.2f} s')
    walls = {}
    for what, plant_ns in (('the plant at its limit', plant['limit']),
                           ('the plant as the batched loop runs it', loop)):
        cpu, wall = bound(plant_ns)
        walls[what] = wall
        print(f'issue 9 sweep ({STEPS:.2g} vehicle-steps, half MFAFLC), {what}: CPU >= '
              f'{cpu:.2f} s, wall >= {wall:.2f} s on {args.cores} cores: at best '
              f'{STEPS / wall:.3g} vehicle-steps/s ({STEPS / wall / TARGET:.2f} of {TARGET:g})')
    if args.sweep:
        got, got_cpu = timed_sweep_cpu(SEEDS, DURATION)
        allowed = ' / '.join(f'{got / w:.2f}x' for w in walls.values())
        print(f'the command itself: {got:.2f} s wall, {got_cpu:.2f} s CPU: '
              f'{STEPS / got:.3g} vehicle-steps/s; the bounds allow {allowed} its speed, '
              f'{TARGET:g} needs {TARGET * got / STEPS:.2f}x')
    print(f'CPU stolen by the hypervisor meanwhile: {steal_s() - steal:.2f} s (both cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
