"""The passive half-car plant vectorised across vehicles, with a polynomial sin and cos of its
own (benchmarks/simd_plant.py), against today's batched loop and the passive step's derived
limit: issue 20's floor, measured.

    python benchmarks/bench_simd_plant.py [--vehicles 8,64,512] [--vehicle-steps 131072]
        [--repeat 5]

* The assembly of the three vector blocks (fused, split, staged; and again with numba's default
  ``error_model='python'``): packed double instructions on ymm/zmm, and any FMA.
* `sincos`: its largest error on a dense grid of |t| <= `POLY_BOUND` against libm and
  against long double (x87, 64-bit mantissa), in ulps; the share of the grid where it is
  libm's value bit for bit.
* Agreement: random cars on random roads (some pitched beyond the bound, so that the scalar
  pass runs) against `graph.run_block` (today's passive loop): the whole record and state.
* Speed: ns per vehicle-step, this thread's CPU time, best of `--repeat`, against
  `bench_batch.batched_loop_ns` (`graph.run_block`, passive) and `bench_batch.limit_ns` (the
  scalar throughput limit) in the same run.  G x steps is `--vehicle-steps` for every G (32
  MiB of record rows by default, beyond the caches; `graph.CALL_VEHICLE_STEPS` bounds a real
  call's to 8 MiB).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys

import numba
import numpy as np

from bench_batch import _best, batched_loop_ns, limit_ns
from bench_runpath import steal_s
from halfcar_bringup.run import graph
from halfcar_plant.model import NSTATES
from halfcar_plant.rundata import RECORD_WIDTH, REC_STATE
from simd_plant import BLOCKS, ORDERS, POLY_BOUND, fresh, fused_block, record_columns, \
    run_simd, sincos, split_block, staged_block


def run_today(x, c, road, dt):
    """The same vehicles through `graph.run_block` (today's loop, passive: kind 0): (states
    after (G, 8), record rows (G, n, 31), result (G, 2): steps done and the non-finite code)."""
    g, n = x.shape[0], road.shape[1]
    x = np.array(x, dtype=float)
    one = np.zeros((g, 1))
    rec = np.zeros((g, n, RECORD_WIDTH))
    result = np.empty((g, 2), dtype=np.int64)
    gate = np.tile([0.0, 0.0, -math.inf, 0.0, 0.0], (g, 1))
    graph.run_block(0, one, one.copy(), np.ascontiguousarray(c), x, np.zeros((g, 2)), gate,
                    np.ascontiguousarray(road), np.arange(g, dtype=np.int64),
                    np.zeros(g, dtype=np.int64), np.full(g, n, dtype=np.int64), dt,
                    np.full(g, 0.02), np.full(g, 2500.0), rec, np.zeros((g, n), dtype=np.int64),
                    result)
    return x, rec, result


def ulps(bound: float = POLY_BOUND, points: int = 200_001) -> dict:
    """Largest error of `sincos` on a grid of |t| <= bound, in ulps of the value, against libm
    (math.sin, math.cos) and against long double (x87, 11 bits more); the share of the grid
    where it is libm's value bit for bit."""
    t = np.linspace(-bound, bound, points)
    got = np.array([sincos(v) for v in t])
    lib = np.array([(math.sin(v), math.cos(v)) for v in t])
    tl = t.astype(np.longdouble)
    exact = np.stack([np.sin(tl), np.cos(tl)], axis=1)
    res = {}
    for j, name in enumerate(('sin', 'cos')):
        ok = lib[:, j] != 0.0
        ulp = np.spacing(np.abs(lib[ok, j]))
        res[name + '_libm'] = float(np.max(np.abs(got[ok, j] - lib[ok, j]) / ulp))
        res[name + '_exact'] = float(np.max(np.abs(
            (got[ok, j].astype(np.longdouble) - exact[ok, j]) / ulp)))
        res[name + '_libm_exact'] = float(np.max(np.abs(
            (lib[ok, j].astype(np.longdouble) - exact[ok, j]) / ulp)))
        res[name + '_equal'] = float(np.mean(got[:, j] == lib[:, j]))
    return res


def random_cars(g: int, n: int, seed: int = 0, amp: float = 0.05, pitch: float = 0.0,
                dt: float = 1e-3):
    """`g` random vehicles (each coefficient of Table 1 times U(0.8, 1.2)), at rest but for a
    pitch of U(-pitch, pitch) [rad], on `n` rows of two random sines under each wheel
    (heights up to `amp` [m], 0.5-8 Hz) and their rates."""
    rng = np.random.default_rng(seed)
    base = np.array([500.0, 910.0, 1.5, 1.5, 1e4, 1e4, 1e3, 1e3, 1e5, 1e5, 30.0, 30.0])
    c = base * rng.uniform(0.8, 1.2, (g, 12))
    x = np.zeros((g, 8))
    x[:, 1] = rng.uniform(-pitch, pitch, g)
    t = np.arange(n) * dt
    road = np.empty((g, n, 4))
    for q in range(g):
        a, f, ph = rng.uniform(0.2, 1.0, 2) * amp, rng.uniform(0.5, 8.0, 2), rng.uniform(0, 6, 2)
        for j in range(2):
            road[q, :, j] = a[j] * np.sin(2 * np.pi * f[j] * t + ph[j])
            road[q, :, 2 + j] = a[j] * 2 * np.pi * f[j] * np.cos(2 * np.pi * f[j] * t + ph[j])
    return x, c, road


def simd_ns(g: int, steps: int, order: int, repeat: int, dt: float = 1e-3,
            stagger: bool = True) -> float:
    """ns per vehicle-step of the block of `order` on `g` random cars x `steps` (best of
    `repeat`): the record columns written (`record_columns`, or, not `stagger`ed, 31 arrays
    of their own), the scalar pass checked each step."""
    x, c, road = random_cars(g, steps)
    X0, C = np.ascontiguousarray(x.T), np.ascontiguousarray(c.T)
    R = np.ascontiguousarray(road.transpose(1, 2, 0))
    cols = record_columns(steps, g) if stagger else tuple(
        np.empty((steps, g)) for _ in range(RECORD_WIDTH))
    zero = np.zeros((2, g))
    st, code = np.empty(g, dtype=np.int64), np.empty(g, dtype=np.int64)

    def call():
        BLOCKS[order](X0.copy(), C, zero, zero, R, cols, dt, 0, steps, st, code)
    call()
    return _best(call, repeat) / (g * steps) * 1e9


def compiled(kernel, staged: bool, g: int = 8):
    """`kernel` (a vector block; `staged`: `staged_block`'s arguments) called once, so that
    it has a signature and its assembly."""
    rows = [tuple(np.zeros(g) for _ in range(NSTATES)) for _ in range(8)]
    cols = tuple(np.zeros((1, g)) for _ in range(RECORD_WIDTH))
    ints = [np.zeros(g, dtype=np.int64) for _ in range(3)]
    stages = tuple(rows[2:]) if staged else ()
    kernel(rows[0], rows[1], np.ones((12, g)), np.zeros((2, g)), np.zeros((2, g)),
           np.zeros((1, 4, g)), cols, ints[0], *stages, 1e-3, 0, 1, ints[1], ints[2])
    return kernel


def packed(kernel) -> dict:
    """Counts of the double-precision arithmetic instructions in `kernel`'s assembly, by
    register width (xmm sd: scalar; ymm/zmm pd: 4 or 8 vehicles at once), FMA included."""
    asm = kernel.inspect_asm(kernel.signatures[0])
    counts = {}
    for op in ('vmulpd', 'vaddpd', 'vsubpd', 'vdivpd', 'vfmadd', 'vmulsd', 'vdivsd'):
        for reg in ('xmm', 'ymm', 'zmm'):
            name = r'vf(n)?m(add|sub)\w*' if op == 'vfmadd' else op
            got = len(re.findall(rf'\b{name}\s+[^\n]*%{reg}', asm))
            if got:
                counts[f'{op} {reg}'] = got
    return counts


def agreement(order: int, g: int = 8, n: int = 2000, **cars) -> dict:
    """The block of `order` against `graph.run_block` on the same random cars: largest
    difference over each record column's range and each state's, the share of the record
    bit-equal, max |theta| seen, whether the steps and codes are the same."""
    x, c, road = random_cars(g, n, **cars)
    want_x, want, res = run_today(x, c, road, 1e-3)
    got_x, got, steps, code = run_simd(x, c, road, 1e-3, order)
    span = np.ptp(want.reshape(-1, RECORD_WIDTH), axis=0)
    span[span == 0] = 1.0
    return dict(record=float(np.max(np.abs(got - want) / span)),
                state=float(np.max(np.abs(got_x - want_x) / np.maximum(np.ptp(
                    want[:, :, REC_STATE:REC_STATE + NSTATES], axis=1), 1e-300))),
                equal=float(np.mean(got == want)),
                theta=float(np.max(np.abs(want[:, :, REC_STATE + 1]))),
                same_steps=bool(np.array_equal(steps, res[:, 0])
                                and np.array_equal(code, res[:, 1])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--vehicles', default='8,64,512')
    ap.add_argument('--vehicle-steps', type=int, default=1 << 17)
    ap.add_argument('--repeat', type=int, default=5)
    args = ap.parse_args(argv)
    steal = steal_s()
    print(f'cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}, '
          f'numba {numba.__version__}')
    x, c, road = random_cars(8, 16)
    for order in range(len(BLOCKS)):
        run_simd(x, c, road, 1e-3, order)
    for name, k in (('fused', fused_block), ('split', split_block), ('staged', staged_block)):
        for em in ('numpy', 'python'):
            got = packed(compiled(fresh(k, em), k is staged_block))
            print(f'asm, {name}, error_model={em}: {got}')
    u = ulps()
    print('sincos on |t| <= {:g}: largest error against libm sin {:.2f} / cos {:.2f} ulp, '
          'against long double {:.2f} / {:.2f} (libm itself {:.2f} / {:.2f}); libm\'s bits '
          'on {:.1%} / {:.1%} of the grid'.format(
              POLY_BOUND, u['sin_libm'], u['cos_libm'], u['sin_exact'], u['cos_exact'],
              u['sin_libm_exact'], u['cos_libm_exact'], u['sin_equal'], u['cos_equal']))
    for what, cars in (('roads up to 5 cm', {}), ('roads up to 30 cm, pitch up to 0.5 rad',
                                                  dict(amp=0.3, pitch=0.5, seed=4))):
        for order, name in enumerate(ORDERS):
            a = agreement(order, **cars)
            print(f'{name}, 8 random cars x 2000 steps, {what} (max |theta| {a["theta"]:.3f}) '
                  f'against graph.run_block: largest difference {a["record"]:.1e} of a record '
                  f'column\'s range, {a["state"]:.1e} of a state\'s; record bit-equal '
                  f'{a["equal"]:.2%}; steps and codes equal: {a["same_steps"]}')
    lim = limit_ns()
    print(f'passive limit (scalar throughput): {lim["limit"]:.0f} ns per vehicle-step')
    for g in (int(v) for v in args.vehicles.split(',')):
        steps = max(1, args.vehicle_steps // g)
        loop = batched_loop_ns(g, steps)
        f, s, p = (simd_ns(g, steps, order, args.repeat) for order in range(3))
        print(f'G = {g:4d} x {steps:5d} steps: batched loop {loop:5.0f} ns; SIMD fused '
              f'{f:5.1f}, split {p:5.1f}, staged {s:5.1f} ns per vehicle-step; fused / loop '
              f'{f / loop:.3f}, split / loop {p / loop:.3f}, fused / limit '
              f'{f / lim["limit"]:.2f}, loop / limit {loop / lim["limit"]:.2f}')
    print(f'CPU stolen by the hypervisor meanwhile: {steal_s() - steal:.2f} s (both cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
