"""The batched core (issue 20): the passive car's batched step against its derived limit, the
step of each controller batched and alone, and peak memory against the batch size.

    python benchmarks/bench_batch.py [--vehicles 8] [--steps 10000] [--memory 100,1000]
        [--memory-duration 5] [--skip-memory]

* Limit (docs/kernels.md, "The batched loop"): a passive vehicle-step of the loop is 10 libm
  calls (sin and cos at the outputs and at each of RK4's four stages), 20 divisions, ~305
  other flops and 280 bytes of memory traffic (the record row written, the road row read).
  Measured here, in the same minutes as the loop: the throughput of independent sin + cos
  pairs, of independent divisions, of the other scalar flops (independent multiply-add
  chains), and numpy's copy bandwidth beyond the caches; the limit is the sum of the shares
  (no overlap assumed between them: an upper bound of the limit, so a lower bound of how far
  the loop is from it).  The loop runs the plant across vehicles, with a polynomial sin and
  cos, so its own limit is measured too: the flops (the polynomial's and the flags' added)
  and divisions at the throughput of loops LLVM vectorises (`packed_ns`), the same bytes.
* Batched step: `graph.run_block` on `--vehicles` passive vehicles (no sinks, the road's rows
  given; the default is a study's call: 8 vehicles x 10,000 steps), ns per vehicle-step; the
  same for PID, iPID and MFAFLC, whose law's share (the loop less the passive one) is set
  against its own limit (`CONTROLLER_COUNTS` at the throughputs measured here);
  then, for each controller, `runner.run_batch` of `RUNS` runs with their metrics (the whole
  per-vehicle cost) against the same runs one `run` each.  Times are this thread's CPU time
  (best of several); ratios are same-run figures; absolute ones still follow the load (shared
  caches and cores).
* Memory: in one child process per size, the peak RSS a batch of N passive runs of
  `--memory-duration` s adds to the process (after a warm-up run), per vehicle: issue 20's
  target is 1,000 vehicles <= 2x the per-vehicle figure of 100.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from bench_runpath import steal_s
from halfcar_controller.gl_partitioned import block_size, partitions

PASSIVE_FLOPS = 305
"""Flops of a passive vehicle-step besides its 10 libm calls and 20 divisions: outputs 59,
RK4 4 x 37 + 98 (docs/kernels.md)."""
PASSIVE_DIVS = 20
"""Divisions of a passive vehicle-step: four per evaluation of the accelerations, five."""
PASSIVE_BYTES = 280
"""Bytes of memory traffic of a passive vehicle-step of the loop: the record row written
(31 x 8) and the road row read (4 x 8); the state and work arrays stay in L1."""
PASSIVE_TRIG_PAIRS = 5
POLY_FLOPS = 27
"""Flops of `model.poly_sincos` (z 1, sin's Horner 10 and its leading terms 3, cos's 8 and 5):
the loop across vehicles has these five times a step instead of libm's calls."""
FLAG_FLOPS = 28
"""Flops of the loop's flags a step: the sum of 17 values times zero and its test (19), the
pitch's |theta| and maxima over the five evaluations (9)."""


RUNS = 16
"""Runs of each controller's batch against the same runs one by one (2 s each)."""


def _best(fn, repeat: int = 5) -> float:
    """Least CPU time of this thread [s] over `repeat` calls of `fn` (CPU, not wall: on a
    machine shared with other sessions the wall time counts their turns too)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - t0)
    return best


def limit_ns() -> dict:
    """The three shares of the passive step's limit [ns], measured now."""
    import numba

    @numba.njit
    def trig(th):
        acc = 0.0
        for i in range(th.size):
            acc += math.sin(th[i]) + math.cos(th[i])
        return acc

    @numba.njit
    def flops(a, b):
        s0 = s1 = s2 = s3 = 0.0
        for i in range(0, a.size, 4):   # four independent chains: throughput, not latency
            s0 = s0 * 0.999 + a[i] * b[i]
            s1 = s1 * 0.999 + a[i + 1] * b[i + 1]
            s2 = s2 * 0.999 + a[i + 2] * b[i + 2]
            s3 = s3 * 0.999 + a[i + 3] * b[i + 3]
        return s0 + s1 + s2 + s3

    @numba.njit
    def divs(a, b):
        acc = 0.0
        for i in range(a.size):   # independent quotients, summed
            acc += a[i] / b[i]
        return acc

    rng = np.random.default_rng(0)
    th = rng.uniform(-0.05, 0.05, 1 << 16)   # the pitch angles of a run: a few degrees
    a, b = rng.random(1 << 16), rng.random(1 << 16) + 0.5
    trig(th[:8])
    flops(a[:8], b[:8])
    divs(a[:8], b[:8])
    pair = _best(lambda: trig(th)) / th.size * 1e9
    flop = _best(lambda: flops(a, b)) / (3 * a.size) * 1e9   # 3 flops per element
    div = _best(lambda: divs(a, b)) / a.size * 1e9
    big = np.empty(1 << 24)   # 128 MiB: beyond every cache
    src = np.ones_like(big)
    np.copyto(big, src)
    bw = 2 * big.nbytes / _best(lambda: np.copyto(big, src), 3)   # read + write [B/s]
    parts = {'trig': PASSIVE_TRIG_PAIRS * pair, 'divisions': PASSIVE_DIVS * div,
             'flops': PASSIVE_FLOPS * flop, 'memory': PASSIVE_BYTES / bw * 1e9}
    parts['limit'] = sum(parts.values())
    parts.update(pair_ns=pair, div_ns=div, flop_ns=flop, bandwidth_gbs=bw / 1e9)
    vflop, vdiv = packed_ns()
    parts['vector'] = {'flops': (PASSIVE_FLOPS + 5 * POLY_FLOPS + FLAG_FLOPS) * vflop,
                       'divisions': PASSIVE_DIVS * vdiv, 'memory': parts['memory'],
                       'flop_ns': vflop, 'div_ns': vdiv}
    parts['vector']['limit'] = sum(parts['vector'][k] for k in ('flops', 'divisions', 'memory'))
    return parts


def packed_ns() -> tuple[float, float]:
    """(ns a flop, ns a division) of loops LLVM vectorises (independent elements, L1-resident
    arrays, no FMA: as the loop across vehicles runs them)."""
    import numba

    @numba.njit(error_model='numpy')
    def madd(a, b, out, reps):
        for _ in range(reps):
            for i in range(a.size):
                out[i] = a[i] * b[i] + out[i] * 0.5
        return out[0]

    @numba.njit(error_model='numpy')
    def quot(a, b, out, reps):
        for _ in range(reps):
            for i in range(a.size):
                out[i] = a[i] / (b[i] + out[i])
        return out[0]

    rng = np.random.default_rng(1)
    a, b = rng.random(1024), rng.random(1024) + 0.5
    out = np.zeros(1024)
    reps = 256
    madd(a, b, out, 1)
    quot(a, b, out, 1)
    flop = _best(lambda: madd(a, b, out, reps)) / (3 * a.size * reps) * 1e9
    div = _best(lambda: quot(a, b, out, reps)) / (a.size * reps) * 1e9
    return flop, div


def batched_loop_ns(vehicles: int, steps: int, controller: str = 'passive') -> float:
    """`run_block` alone on `vehicles` vehicles of `controller` (its preset, the random road's
    rows given, no sinks): ns per vehicle-step (best of 5)."""
    from halfcar_bringup.run import graph
    from halfcar_bringup.run.spec import RunSpec

    spec = RunSpec.from_sources(controller, 'random', steps / 1000.0)
    road_, plant, ctrl = spec.build()
    kind, p, s = ctrl.kernel_args(plant.dt)
    rows = road_.sample_block(0, steps, plant.dt)
    n = vehicles
    road = np.ascontiguousarray(np.broadcast_to(rows, (n, steps, 4)))
    c = np.ascontiguousarray(np.broadcast_to(plant.params.vector, (n, 12)))
    cp = np.ascontiguousarray(np.broadcast_to(p, (n, np.size(p))), dtype=float)
    lanes = np.arange(n, dtype=np.int64)
    count = np.full(n, steps, dtype=np.int64)
    rec = np.empty((n, steps, 31))
    events = np.zeros((n, steps), dtype=np.int64)
    result = np.empty((n, 2), dtype=np.int64)

    def call():
        cs = np.zeros((n, np.size(s)))   # each call from the controller's first step
        x, ua = np.zeros((n, 8)), np.zeros((n, 2))
        g = np.tile([0.0, 0.0, -math.inf, 0.0, 0.0], (n, 1))
        graph.run_block(int(kind), cp, cs, c, x, ua, g, road, lanes,
                        np.zeros(n, dtype=np.int64), count, plant.dt, np.full(n, 0.02),
                        np.full(n, 2500.0), rec, events, result)
    call()
    return _best(call) / (n * steps) * 1e9


def gl_counts(window: int = 1000) -> tuple[float, float]:
    """(packed flops, bytes read from L2) a step of MFAFLC's GL sum of one order by blocks
    (`gl_partitioned`, B = `block_size(window)`, P partitions, 2B-point FFTs): the direct
    partition, two signals x B multiply-adds; per block of B steps one forward and one inverse
    FFT (4 N log2 N flops each, as counted for the FFTs' butterflies) and P x N complex
    multiply-adds (8 flops); the block reads the partitions' spectra and the delay line, P x N
    complex numbers each."""
    B = block_size(window)
    P, N = partitions(window, B), 2 * B
    flops = 2 * 2 * B + 2 + (2 * 4 * N * math.log2(N) + 8 * P * N) / B
    return flops, 2 * P * N * 16 / B


_GL_FLOPS, _GL_BYTES = (round(v) for v in gl_counts())
CONTROLLER_COUNTS = {
    'pid': (28, 0, 0, 0),
    'ipid': (70, 0, 0, 0),
    'mfaflc': (0, _GL_FLOPS + 980 + 250 + 250 + 228, 4, _GL_BYTES),
}
"""Per vehicle-step of each controller's law, counted from its kernel (docs/kernels.md, "Each
controller's limit"): (scalar flops, flops of loops LLVM vectorises within the vehicle,
divisions, bytes read from L2).  PID: the travel check 8, two corners' law 10 each; iPID: the
ESO 40 besides; MFAFLC: the GL sum of one order by blocks (`gl_counts`: 610 flops at B = 64,
L = 1000; 722 at B = 32), 20 exponentials 980 (24 in `mfaflc_step`), psi and f_hat 250, the
adaptive law 250, and the ESO, travel, signals, grades' arguments, normalising and the base
law 228, all packed (the law runs across vehicles, `mfaflc_lanes`; until then the 228 were
scalar); 4 divisions (counted at the scalar cost: an upper bound); the block's partition
spectra and delay line (960 bytes a step at B = 64, 1,984 at B = 32)."""


def l2_read_ns_per_byte() -> float:
    """ns a byte read from a 256 KiB array (beyond L1, inside L2), summed by a vector loop."""
    import numba

    @numba.njit(fastmath=True)
    def total(a, reps):
        acc = 0.0
        for _ in range(reps):
            for i in range(a.size):
                acc += a[i]
        return acc

    a = np.ones(1 << 15)
    total(a, 1)
    return _best(lambda: total(a, 64)) / (64 * a.nbytes) * 1e9


def controller_limit_ns(controller: str, lim: dict, l2_ns: float) -> float:
    """The limit of `controller`'s law [ns a vehicle-step]: its counts at the measured
    throughputs, no overlap between them (an upper bound of the limit)."""
    scalar, packed, divs, l2 = CONTROLLER_COUNTS[controller]
    return (scalar * lim['flop_ns'] + packed * lim['vector']['flop_ns'] + divs * lim['div_ns']
            + l2 * l2_ns)


def run_ns(controller: str, vehicles: int, duration: float) -> tuple[float, float]:
    """(batched, one by one) ns per vehicle-step of `vehicles` runs with their metrics."""
    from halfcar_bringup.run.runner import run, run_batch
    from halfcar_bringup.run.spec import RunSpec

    specs = [RunSpec.from_sources(controller, 'random', duration, road_params={'seed': s},
                                  plant={'sprung_mass': 450.0 + s % 100})
             for s in range(vehicles)]
    run(specs[0])
    steps = sum(s.steps for s in specs)
    batched = _best(lambda: run_batch(specs), 3) / steps * 1e9
    alone = _best(lambda: [run(s) for s in specs], 3) / steps * 1e9
    return batched, alone


MEMORY_CHILD = '''
import json, sys
from halfcar_bringup.run.runner import run, run_batch
from halfcar_bringup.run.spec import RunSpec
n, duration = int(sys.argv[1]), float(sys.argv[2])
specs = [RunSpec.from_sources('passive', 'random', duration, road_params={'seed': s})
         for s in range(n)]
def hwm():   # this process's own peak (ru_maxrss would keep the parent's across exec)
    line = next(x for x in open('/proc/self/status') if x.startswith('VmHWM'))
    return int(line.split()[1])
run(specs[0])
base = hwm()
results = run_batch(specs)
peak = hwm()
assert all(r.stats.steps == specs[0].steps for r in results)
print(json.dumps({'base_kb': base, 'peak_kb': peak}))
'''


def memory(n: int, duration: float) -> dict:
    """Peak RSS (VmHWM) `n` passive runs in one batch add to a child process [kB]; per vehicle."""
    out = subprocess.run([sys.executable, '-c', MEMORY_CHILD, str(n), str(duration)],
                         capture_output=True, text=True, check=True).stdout
    m = json.loads(out)
    m['added_kb'] = m['peak_kb'] - m['base_kb']
    m['per_vehicle_kb'] = m['added_kb'] / n
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--vehicles', type=int, default=8)
    ap.add_argument('--steps', type=int, default=10_000)
    ap.add_argument('--memory', default='100,1000')
    ap.add_argument('--memory-duration', type=float, default=5.0)
    ap.add_argument('--skip-memory', action='store_true')
    args = ap.parse_args(argv)
    steal = steal_s()
    lim = limit_ns()
    loop = batched_loop_ns(args.vehicles, args.steps)
    print(f'cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}')
    print(f'passive limit: {lim["limit"]:.0f} ns per vehicle-step = 5 sin+cos pairs '
          f'{lim["trig"]:.0f} ({lim["pair_ns"]:.1f} ns a pair) + {PASSIVE_DIVS} divisions '
          f'{lim["divisions"]:.0f} ({lim["div_ns"]:.2f} ns each) + {PASSIVE_FLOPS} flops '
          f'{lim["flops"]:.0f} ({lim["flop_ns"]:.2f} ns a flop) + {PASSIVE_BYTES} B '
          f'{lim["memory"]:.0f} ({lim["bandwidth_gbs"]:.1f} GB/s)')
    vec = lim['vector']
    print(f'passive limit across vehicles (packed, no libm): {vec["limit"]:.0f} ns per '
          f'vehicle-step = {PASSIVE_FLOPS + 5 * POLY_FLOPS + FLAG_FLOPS} flops '
          f'{vec["flops"]:.0f} ({vec["flop_ns"]:.3f} ns a flop) + {PASSIVE_DIVS} divisions '
          f'{vec["divisions"]:.0f} ({vec["div_ns"]:.2f} ns each) + {PASSIVE_BYTES} B '
          f'{vec["memory"]:.0f}')
    print(f'batched passive loop ({args.vehicles} vehicles x {args.steps} steps a call, no '
          f'sinks): {loop:.0f} ns per vehicle-step = {loop / lim["limit"]:.2f}x the scalar '
          f'limit, {loop / vec["limit"]:.2f}x the limit across vehicles (target <= 3)')
    l2_ns = l2_read_ns_per_byte()
    for c in CONTROLLER_COUNTS:
        own = batched_loop_ns(args.vehicles, args.steps, c) - loop
        scalar, packed, divs, l2 = CONTROLLER_COUNTS[c]
        cl = controller_limit_ns(c, lim, l2_ns)
        print(f'{c}: the batched loop {loop + own:.0f} ns per vehicle-step, its law {own:.0f} '
              f'over passive; the law\'s limit {cl:.0f} ns ({scalar} scalar flops, {packed} '
              f'packed, {divs} divisions, {l2} B from L2 at {1 / l2_ns:.0f} GB/s): '
              f'{own / cl:.2f}x')
    for c in ('passive', 'pid', 'ipid', 'mfaflc'):
        b, a = run_ns(c, RUNS, 2.0)
        print(f'{c}: run_batch of {RUNS} x 2 s with metrics {b:.0f} ns per '
              f'vehicle-step, one run each {a:.0f} ns: ratio {b / a:.3f}')
    print(f'CPU stolen by the hypervisor meanwhile: {steal_s() - steal:.2f} s (both cores)')
    if not args.skip_memory:
        sizes = [int(v) for v in args.memory.split(',')]
        got = {n: memory(n, args.memory_duration) for n in sizes}
        for n, m in got.items():
            print(f'memory, {n} passive x {args.memory_duration:g} s: base '
                  f'{m["base_kb"] / 1024:.0f} MB, peak {m["peak_kb"] / 1024:.0f} MB, added '
                  f'{m["added_kb"] / 1024:.1f} MB = {m["per_vehicle_kb"]:.1f} kB per vehicle')
        lo, hi = got[sizes[0]], got[sizes[-1]]
        print(f'per vehicle, {sizes[-1]} against {sizes[0]}: '
              f'{hi["per_vehicle_kb"] / lo["per_vehicle_kb"]:.2f} (target <= 2)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
