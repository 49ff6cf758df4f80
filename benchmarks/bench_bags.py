"""Bag writing and reading, each as a ratio against the old bag module in the same run.

    python benchmarks/bench_bags.py [--seconds S] [--long S] [--repeat N]

Baseline: `baseline_bagio.py`, the bag module as it was before the split (its
`BagRecorder.record`, a struct template per step, and its `read_bag`, which
read the whole bag through rosbags into memory). The signals are a real MFAFLC
run on the random road (10 s, tiled with shifted stamps to `--seconds`).

- write: µs per step of the old `record`, the new `record` and the new
  `write_block` (blocks of 1000 steps); the bytes of each payload are the same.
- read: µs per step of the old `read_bag`, the new `read_bag` and the new
  `iter_blocks` with per-block statistics (what a metrics accumulator does).
- memory: peak RSS (VmHWM) of a fresh process that iterates the blocks of a 10 s bag
  and of a `--long` s bag (flat = 1.00), and of the old reader on the 10 s bag.
- command (`--command S`, 0 to skip): wall time of ``halfcar metrics BAG`` of a real
  ``halfcar run --controller mfaflc --road random --duration S`` bag, start-up included,
  against the pre-issue command on the same bag: a fresh process that reads it with the
  old `read_bag` and computes `metrics.compute_metrics` (what ``halfcar metrics`` did);
  peak RSS of both, and of ``halfcar metrics`` of a 10 s bag.
Median of `--repeat` runs; numbers on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline_bagio as old  # noqa: E402

from halfcar_bags.reader import iter_blocks, read_bag  # noqa: E402
from halfcar_bags.writer import BagRecorder  # noqa: E402
from halfcar_plant.rundata import RunData  # noqa: E402
from halfcar_bringup.run import runner  # noqa: E402
from halfcar_bringup.run.spec import RunSpec  # noqa: E402


class _Out:
    """The plant outputs of one step, as `record` takes them."""

    def __init__(self, run: RunData, i: int):
        for name in ('heave_acc', 'pitch_acc', 'corner_pos', 'corner_vel', 'corner_acc',
                     'deflection', 'deflection_rate', 'tyre_deflection', 'tyre_load'):
            setattr(self, name, getattr(run, name)[i])


def signals(seconds: float) -> RunData:
    base = runner.run(RunSpec.from_sources("mfaflc", "random", 10.0),
                      runner.Sinks(keep_data=True)).data
    reps = int(np.ceil(seconds / 10.0))
    run = RunData(**{f.name: np.concatenate([getattr(base, f.name)] * reps)
                     for f in fields(RunData)})
    n = int(round(seconds * 1000))
    run = RunData(**{f.name: getattr(run, f.name)[:n] for f in fields(RunData)})
    run.t = np.arange(n) * 1e-3
    return run


def _steps(run: RunData):
    x = np.hstack([run.position, run.velocity])
    return [(run.t[i], run.road[i], run.road_rate[i], _Out(run, i), x[i], run.force[i])
            for i in range(len(run))]


def write_old(run, steps, path):
    t0 = time.perf_counter()
    with old.BagRecorder(path) as rec:
        for s in steps:
            rec.record(*s)
    return time.perf_counter() - t0


def write_record(run, steps, path):
    t0 = time.perf_counter()
    with BagRecorder(path) as rec:
        for s in steps:
            rec.record(*s)
    return time.perf_counter() - t0


def write_blocks(run, steps, path):
    blocks = [RunData(**{f.name: getattr(run, f.name)[i:i + 1000] for f in fields(RunData)})
              for i in range(0, len(run), 1000)]
    t0 = time.perf_counter()
    with BagRecorder(path) as rec:
        for b in blocks:
            rec.write_block(b)
    return time.perf_counter() - t0


def read_old(path):
    t0 = time.perf_counter()
    old.read_bag(path)
    return time.perf_counter() - t0


def read_new(path):
    t0 = time.perf_counter()
    read_bag(path)
    return time.perf_counter() - t0


def read_blocks(path):
    t0 = time.perf_counter()
    peak = 0.0
    for b in iter_blocks(path):
        peak = max(peak, float(np.max(np.abs(b.heave_acc))))
    return time.perf_counter() - t0


_RSS = '''
import sys
sys.path.insert(0, {bench!r})
if {old!r}:
    import baseline_bagio as m
    run = m.read_bag({path!r})
else:
    from halfcar_bags.reader import iter_blocks
    import numpy as np
    peak = 0.0
    for b in iter_blocks({path!r}):
        peak = max(peak, float(np.max(np.abs(b.heave_acc))))
print([ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0])
'''


def peak_rss_kb(path: Path, use_old: bool = False) -> int:
    code = _RSS.format(bench=str(Path(__file__).resolve().parent), old=use_old, path=str(path))
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


_OLD_METRICS = '''
import sys, json
sys.path.insert(0, {bench!r})
import baseline_bagio as old
from halfcar_bags.reader import read_metadata
from halfcar_bringup.metrics.compute import compute_metrics
from halfcar_plant.model import VehicleParams
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve
meta = read_metadata({path!r})
values = resolve(PLANT_PARAMETERS, json.loads(meta.get('halfcar.plant_parameters', '{{}}')),
                 node='plant_node')
m = compute_metrics(old.read_bag({path!r}), VehicleParams.from_parameters(values),
                    json.loads(meta.get('halfcar.steady_state_from', 'null')),
                    bump=meta.get('halfcar.road') == 'bump')
print(json.dumps(m))
'''


def _timed_process(argv) -> tuple[float, int, str]:
    """(wall [s], peak RSS [kB], stdout) of a fresh process."""
    t0 = time.perf_counter()
    out = subprocess.run(['/usr/bin/time', '-f', '%M', *argv], capture_output=True, text=True,
                         check=True)
    wall = time.perf_counter() - t0
    return wall, int(out.stderr.split()[-1]), out.stdout


def metrics_command(tmp: Path, seconds: float, repeat: int) -> None:
    """``halfcar metrics`` of an MFAFLC random-road bag against the pre-issue command."""
    cli = [sys.executable, '-m', 'halfcar_bringup.cli.main']
    bags = {}
    for s in (10.0, seconds):
        subprocess.run(cli + ['run', '--controller', 'mfaflc', '--road', 'random', '--duration',
                              repr(s), '--out', str(tmp / f'cmd{s:g}'), '--quiet'],
                       check=True, stdout=subprocess.DEVNULL)
        bags[s] = tmp / f'cmd{s:g}' / 'mfaflc_random'
    new = [_timed_process(cli + ['metrics', str(bags[seconds]), '--json'])
           for _ in range(repeat)]
    short = _timed_process(cli + ['metrics', str(bags[10.0]), '--json'])
    code = _OLD_METRICS.format(bench=str(Path(__file__).resolve().parent), path=str(bags[seconds]))
    old_wall, old_rss, old_out = _timed_process([sys.executable, '-c', code])
    mine, theirs = json.loads(new[0][2]), json.loads(old_out)
    same = max(abs(mine[k] - theirs[k]) / max(abs(theirs[k]), 1e-300)
               for k in theirs if isinstance(theirs[k], float) and 'wk' not in k
               and theirs[k] == theirs[k])
    wall = statistics.median(w for w, _, _ in new)
    print(f'command halfcar metrics of a {seconds:g} s bag: {wall:.2f} s (median of {repeat}: '
          f'{", ".join(f"{w:.2f}" for w, _, _ in new)}), peak RSS {new[0][1] / 1e3:.0f} MB '
          f'(10 s bag: {short[1] / 1e3:.0f} MB, ratio {new[0][1] / short[1]:.2f}); old read_bag + '
          f'compute_metrics {old_wall:.1f} s, {old_rss / 1e3:.0f} MB: {old_wall / wall:.1f}x '
          f'faster (target 10x); largest relative difference of the metrics but Wk RMS '
          f'{same:.1e}')


def median(fn, *args, repeat: int) -> float:
    return statistics.median(fn(*args) for _ in range(repeat))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=30.0, help='simulated seconds per bag')
    ap.add_argument('--long', type=float, default=600.0, help='length of the memory bag [s]')
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--command', type=float, default=600.0,
                    help='length of the bag for the `halfcar metrics` command [s] (0: skip)')
    args = ap.parse_args()
    run = signals(args.seconds)
    steps = _steps(run)
    n = len(run)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        k = iter(range(10**6))

        def fresh():
            return tmp / f'b{next(k)}'

        def timed(fn):
            return statistics.median(fn(run, steps, fresh()) for _ in range(args.repeat))
        w_old, w_rec, w_blk = timed(write_old), timed(write_record), timed(write_blocks)
        print(f'write  old record {w_old / n * 1e6:6.2f} µs/step | new record '
              f'{w_rec / n * 1e6:6.2f} µs/step ({w_old / w_rec:4.1f}x) | write_block '
              f'{w_blk / n * 1e6:6.2f} µs/step ({w_old / w_blk:4.1f}x)')
        bag = fresh()
        write_blocks(run, steps, bag)
        r_old = median(read_old, bag, repeat=args.repeat)
        r_new = median(read_new, bag, repeat=args.repeat)
        r_blk = median(read_blocks, bag, repeat=args.repeat)
        print(f'read   old read_bag {r_old / n * 1e6:6.2f} µs/step | new read_bag '
              f'{r_new / n * 1e6:6.2f} µs/step ({r_old / r_new:4.1f}x) | iter_blocks '
              f'{r_blk / n * 1e6:6.2f} µs/step ({r_old / r_blk:4.1f}x)')
        short, long_ = fresh(), fresh()
        write_blocks(signals(10.0), None, short)
        long_run = signals(args.long)
        write_blocks(long_run, None, long_)
        del long_run
        m_short, m_long = peak_rss_kb(short), peak_rss_kb(long_)
        m_old = peak_rss_kb(short, use_old=True)
        print(f'memory iter_blocks peak RSS {m_short / 1e3:.0f} MB (10 s bag), '
              f'{m_long / 1e3:.0f} MB ({args.long:g} s bag): ratio {m_long / m_short:.2f} '
              f'(flat = 1.00); old read_bag on the 10 s bag {m_old / 1e3:.0f} MB')
        if args.command:
            metrics_command(tmp, args.command, args.repeat)


if __name__ == '__main__':
    main()
