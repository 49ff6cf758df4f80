"""Lockstep graph through run_graph.sh against halfcar run: payloads and speed (needs ROS 2 Jazzy).

    python benchmarks/bench_ros_lockstep.py [--seconds S] [--busy N] [--roads R..]
        [--controllers C..]

For each road x controller: run_graph.sh (road_node, the controller node, plant_node,
ros2 bag record) for S seconds of sim time, then ``halfcar run`` of the same case;
every payload of the two bags is compared byte for byte (by topic and stamp).  With
``--busy N``, N busy-loop processes compete for the cores during the ROS runs.
Printed per run: identical or not, the plant's steps/s wall (from its last report), and
the ratios against the 1500 steps/s target and against the embedded graph's steps/s
(`run.runner.run` in this process, no recording, measured in the same run: the baseline).
"""

from __future__ import annotations

import argparse
import os
import random
import re
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader

from halfcar_bringup.run.runner import run
from halfcar_bringup.run.spec import RunSpec

TARGET = 1500.0


def payloads(bag: Path) -> dict:
    out: dict = {}
    for f in sorted(bag.glob('*.mcap')):
        with open(f, 'rb') as fh:
            for _, channel, message in make_reader(fh).iter_messages():
                sec, nsec = struct.unpack_from('<iI', message.data, 4)
                out.setdefault(channel.topic, {}).setdefault(
                    sec * 1_000_000_000 + nsec, []).append(bytes(message.data))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=3.0)
    p.add_argument('--busy', type=int, default=0)
    p.add_argument('--roads', nargs='+', default=['bump', 'sine', 'random'])
    p.add_argument('--controllers', nargs='+', default=['passive', 'pid', 'ipid', 'mfaflc'])
    opts = p.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 200)))
    failures = 0
    print(f'{opts.seconds:g} s per run, {opts.busy} busy loops; steps/s from the plant')
    with tempfile.TemporaryDirectory() as tmp:
        for road in opts.roads:
            for ctrl in opts.controllers:
                out = Path(tmp) / f'{ctrl}_{road}'
                busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                        for _ in range(opts.busy)]
                try:
                    proc = subprocess.run(['ros2', 'run', 'halfcar_bringup', 'run_graph.sh',
                                           '--controller', ctrl, '--road', road, '--duration',
                                           str(opts.seconds), '--out', str(out / 'ros')],
                                          env=env, capture_output=True, text=True)
                finally:
                    for b in busy:
                        b.kill()
                t0 = time.perf_counter()
                run(RunSpec.from_sources(ctrl, road, opts.seconds))
                emb_rate = opts.seconds * 1000 / (time.perf_counter() - t0)
                subprocess.run([sys.executable, '-m', 'halfcar_bringup.cli.main', 'run',
                                '--controller', ctrl, '--road', road, '--duration',
                                str(opts.seconds), '--out', str(out / 'emb'), '--quiet'],
                               check=True, capture_output=True)
                text = proc.stdout + proc.stderr
                rates = re.findall(r'stopped \(.*?\(([0-9]+) steps/s wall\)', text)
                rate = float(rates[-1]) if rates else 0.0
                bags = [d for d in (out / 'ros').iterdir() if d.is_dir()]
                same = (proc.returncode == 0 and len(bags) == 1
                        and payloads(bags[0]) == payloads(out / 'emb' / f'{ctrl}_{road}'))
                failures += not same
                print(f'{road:<7} {ctrl:<8} {"identical" if same else "DIFFERENT":<10} '
                      f'{rate:6.0f} steps/s  /1500 {rate / TARGET:5.2f}  '
                      f'/embedded({emb_rate:.0f}) '
                      f'{rate / emb_rate:5.2f}')
                if proc.returncode:
                    print(text[-2000:])
    print('all identical' if not failures else f'{failures} runs differ')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
