"""Preview MPC: the time of each controller update in the node's code path.

The node calls ``core.update(t, meas, dt)`` once per sample (controller_node.py); this
runs the same call inside a closed loop (the embedded graph's Python path, bump and
random presets) and times every call with perf_counter_ns.  Printed: the solve steps
(every hold_steps-th update: estimator + QP) and the held steps (estimator only), each
median and p99 [us], and OSQP's iterations.  Usage: python benchmarks/bench_mpc.py
[--duration S] [--set NAME=VALUE ...] (mpc_node parameters).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from halfcar_bringup.run.graph import run_graph
from halfcar_bringup.run.param_files import parse_set
from halfcar_bringup.run.spec import RunSpec


class Timed:
    """The controller, each update timed."""

    def __init__(self, core):
        self.core = core
        self.ns = []

    def update(self, t, meas, dt):
        t0 = time.perf_counter_ns()
        u = self.core.update(t, meas, dt)
        self.ns.append(time.perf_counter_ns() - t0)
        return u


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=3.0)
    ap.add_argument('--set', action='append', default=[])
    args = ap.parse_args(argv)
    sources = [parse_set([f'mpc_node.{s}' for s in args.set])] if args.set else []
    for road in ('bump', 'random'):
        spec = RunSpec.from_sources('mpc', road, args.duration, sources)
        road_obj, plant, core = spec.build()
        timed = Timed(core)
        run_graph(road_obj, plant, timed, spec.duration)
        us = np.array(timed.ns[1:]) / 1e3     # the first builds the QP: not a step
        hold = core.settings.hold_steps
        k = np.arange(1, len(timed.ns))
        solve, held = us[k % hold == 0], us[k % hold != 0]
        it = np.array(core.solve_iterations)
        held_text = (f'held steps median {np.median(held):.1f} us, p99 '
                     f'{np.percentile(held, 99):.1f} us' if held.size else 'no held steps')
        print(f'mpc {road}: {len(us)} updates, hold_steps {hold} '
              f'(solves at {1.0 / (hold * spec.dt):.0f} Hz); solve steps '
              f'median {np.median(solve):.1f} us, p99 {np.percentile(solve, 99):.1f} us, '
              f'max {solve.max():.1f} us; {held_text}; OSQP iterations median '
              f'{np.median(it):.0f}, p99 {np.percentile(it, 99):.0f}, max {it.max()}')


if __name__ == '__main__':
    main()
