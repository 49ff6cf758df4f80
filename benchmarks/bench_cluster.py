"""The sweep's cluster path: per-task overhead and batch size on a multi-process Dask cluster.

    python benchmarks/bench_cluster.py [--workers 2] [--runs 192] [--duration 0.05]
        [--batches 1,4,16,64]

A `distributed.LocalCluster` (scheduler and `--workers` worker processes of one thread, on
loopback) runs (1) empty tasks: the scheduler's and the transport's own cost per task, and
(2) issue 20's tasks (`sweep.run_points`: one batch of points) of `--runs` short PID runs in
batches of each size: wall per run against the same batches on this process's threads
(`LocalExecutor`).  docs/sweep.md turns these into how a study scales on an existing cluster
(dask-jobqueue, Kubernetes): the batch size that keeps the scheduler's share small.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from functools import partial

from bench_runpath import steal_s


def _noop(i):
    return i


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--runs', type=int, default=192)
    ap.add_argument('--duration', type=float, default=0.05)
    ap.add_argument('--batches', default='1,4,16,64')
    args = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    from halfcar_bringup.run.executors import DaskExecutor, LocalExecutor
    from halfcar_bringup.studies import sweep

    study = sweep.Study(('pid',), 'random', {}, range(1, args.runs + 1), args.duration)
    points = list(study.points())
    steal = steal_s()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      host='127.0.0.1', dashboard_address=None, silence_logs=50) as cluster:
        with Client(cluster) as client:
            n = 2000
            client.gather(client.map(_noop, range(50), pure=False))   # warm
            t0 = time.perf_counter()
            client.gather(client.map(_noop, range(n), pure=False))
            noop = (time.perf_counter() - t0) / n
        print(f'cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}')
        print(f'empty task on {args.workers} worker processes: {noop * 1e3:.2f} ms a task '
              f'({n} tasks, submitted at once)')
        with DaskExecutor(cluster.scheduler_address) as dask_ex, \
                LocalExecutor(args.workers) as local_ex:
            task = partial(sweep.run_points, study)
            for ex in (dask_ex, local_ex):   # warm: every worker loads the kernels
                list(ex.map_unordered(task, sweep.chunks(points[:4 * args.workers], 1)))
            for size in [int(b) for b in args.batches.split(',')]:
                walls = {}
                for name, ex in (('dask', dask_ex), ('threads', local_ex)):
                    t0 = time.perf_counter()
                    rows = sum(len(r) for _, r in ex.map_unordered(
                        task, sweep.chunks(points, size)))
                    walls[name] = time.perf_counter() - t0
                    assert rows == len(points)
                tasks = -(-len(points) // size)
                extra = (walls['dask'] - walls['threads']) / tasks
                ms = {k: v / len(points) * 1e3 for k, v in walls.items()}
                print(f'batch {size:3d} ({tasks} tasks): dask {ms["dask"]:.2f} ms a run, '
                      f'threads {ms["threads"]:.2f} ms a run; '
                      f'dask - threads {extra * 1e3:.2f} ms a task')
    print(f'CPU stolen by the hypervisor meanwhile: {steal_s() - steal:.2f} s (both cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
