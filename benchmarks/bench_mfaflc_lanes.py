"""MFAFLC's law across vehicles (`mfaflc_lanes`) against `mfaflc_step` one vehicle at a time.

    python benchmarks/bench_mfaflc_lanes.py [--vehicles 8] [--steps 20000]

Both step the same vehicles (the sweep's MFAFLC after 50 steps, random measurements) in a
compiled loop of their own, nothing else: the scalar kernel per vehicle; the columns'
three loops with the GL sums between (`lanes_step`), each part timed apart too.  Printed: ns
a vehicle-step, best of five, and the ratio lanes / scalar measured in the same run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bench_runpath import steal_s
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller import mfaflc_lanes as ml
from halfcar_controller.mfaflc import P_FIXED, S_FIXED, mfaflc_step
from halfcar_plant.jit import kernel


@kernel(nrt=False)
def scalar_loop(cp, cs, Y, n, dt, u, m):
    for _ in range(n):
        for q in range(cp.shape[0]):
            for v in range(10):
                m[v] = Y[2 + v, q]
            mfaflc_step(cp[q], cs[q], m, dt, u)


@kernel(vector=True, nrt=False)
def lanes_loop(cp, cs, lanes, PT, ST, Y, W, U, how, n, dt, two, four):
    rows = (Y[0], Y[1], Y[2], Y[3], Y[4], Y[5], Y[6], Y[7], Y[8], Y[9], Y[10], Y[11], Y[12],
            Y[13], Y[14], Y[15])
    for _ in range(n):
        ml.lanes_step(cp, cs, lanes, PT, ST, rows, W, U, how, dt, two, four)


@kernel(vector=True, nrt=False)
def part_loop(part, cp, cs, lanes, PT, ST, Y, W, how, n, dt, two, four):
    G = PT.shape[1]
    for _ in range(n):
        if part == 0:
            ml.lanes_front(PT, ST, W, G, Y[4], Y[5], Y[8], Y[9], Y[10], Y[11])
        elif part == 1:
            for q in range(lanes.shape[0]):
                ml.lanes_gl(cp[q], cs[q], W, q, two, four)
        elif part == 2:
            ml.lanes_grades(PT, ST, W, G, how)
        else:
            ml.lanes_back(PT, ST, W, G, dt)


def vehicles(G: int):
    """Rows of G of the sweep's MFAFLC controllers after 50 steps, and a measurement."""
    rng = np.random.default_rng(0)
    _, _, ctrl = RunSpec.from_sources('mfaflc', 'random', 1.0).build()
    _, p, s = ctrl.kernel_args(1e-3)
    for _ in range(50):
        mfaflc_step(p, s, rng.normal(0, 0.03, 10), 1e-3, np.zeros(2))
    Y = np.zeros((16, max(G, ml.columns(G))))
    Y[2:12, :G] = rng.normal(0, 0.03, (10, G))
    return np.tile(p, (G, 1)), np.tile(s, (G, 1)), Y


def best(f, reset, count) -> float:
    times = []
    for _ in range(5):
        reset()
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times) / count * 1e9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--vehicles', type=int, default=8)
    ap.add_argument('--steps', type=int, default=20000)
    args = ap.parse_args(argv)
    G, n = args.vehicles, args.steps
    cp, cs0, Y = vehicles(G)
    cols = ml.columns(G)
    if cols == 0:
        raise SystemExit(f'--vehicles {G}: the loops take 3 to {ml.LP} vehicles a call')
    cs = cs0.copy()
    lanes = np.arange(G)
    PT, ST, W = np.empty((P_FIXED, cols)), np.zeros(S_FIXED * ml.LP), np.zeros(ml.W_ROWS * ml.LP)
    cov = np.zeros(G, dtype=np.int64)
    U, how = np.zeros((2, G)), np.full(G, ml.LANES)
    two, four, u, m = np.empty(2), np.empty(4), np.empty(2), np.empty(10)

    def reset():
        cs[:] = cs0
        ml.columns_in(cp, cs, lanes, PT, ST, cov)

    scalar_loop(cp, cs, Y, 2, 1e-3, u, m)
    lanes_loop(cp, cs, lanes, PT, ST, Y, W, U, how, 2, 1e-3, two, four)
    steal = steal_s()
    scalar = best(lambda: scalar_loop(cp, cs, Y, n, 1e-3, u, m), reset, n * G)
    lanes_ns = best(lambda: lanes_loop(cp, cs, lanes, PT, ST, Y, W, U, how, n, 1e-3, two, four),
                    reset, n * G)
    parts = []
    for part in range(4):
        part_loop(part, cp, cs, lanes, PT, ST, Y, W, how, 2, 1e-3, two, four)
        parts.append(best(lambda: part_loop(part, cp, cs, lanes, PT, ST, Y, W, how, n, 1e-3,
                                            two, four), reset, n * G))
    steal = steal_s() - steal
    print(f'MFAFLC law, {G} vehicles ({cols} columns), ns a vehicle-step, best of 5:')
    print(f'  mfaflc_step per vehicle {scalar:.1f}; across vehicles {lanes_ns:.1f} '
          f'(front {parts[0]:.1f}, GL sums {parts[1]:.1f}, grades {parts[2]:.1f}, '
          f'law {parts[3]:.1f})')
    print(f'  ratio across / per vehicle {lanes_ns / scalar:.3f}; CPU stolen meanwhile '
          f'{steal:.2f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
