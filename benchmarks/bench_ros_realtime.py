"""Realtime graph at 1 kHz with the recorder, through run_graph.sh (needs ROS 2 Jazzy).

    python benchmarks/bench_ros_realtime.py [--seconds S] [--controller C] [--road R]

run_graph.sh with ``mode: realtime`` for every node (default 60 s, pid on the sine
road): road_node, the controller node, plant_node and ros2 bag record.  Printed: the
plant's late ticks (a tick starting > 0.5 ms after its due time), stale commands (the
answer to t_k-1 missing at tick k) after the first command_timeout, missing road
samples and watchdog trips, each as a share of the ticks against the targets
(<= 1 % late, 0 stale, 0 missing, 0 trips), and the bag: messages per topic against
S * 1000 and whether road and plant stamps are the same set.  The baseline is the
ideal schedule of this run (S * 1000 ticks).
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
from pathlib import Path

from mcap.reader import make_reader


def stamps(bag: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for f in sorted(bag.glob('*.mcap')):
        with open(f, 'rb') as fh:
            for _, channel, message in make_reader(fh).iter_messages():
                sec, nsec = struct.unpack_from('<iI', message.data, 4)
                out.setdefault(channel.topic, []).append(sec * 1_000_000_000 + nsec)
    return out


def steal_s() -> float:
    """CPU time [s] the hypervisor took from this machine's CPUs so far (/proc/stat)."""
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
    return int(fields[8]) / os.sysconf('SC_CLK_TCK') if len(fields) > 8 else 0.0


def count(text: str, name: str) -> int:
    found = re.findall(rf'{name} ([0-9]+)', text.split('stopped (')[-1])
    return int(found[0]) if found else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=60.0)
    p.add_argument('--controller', default='pid')
    p.add_argument('--road', default='sine')
    opts = p.parse_args(argv)
    n = int(round(opts.seconds * 1000))
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 200)))
    load_before = Path('/proc/loadavg').read_text().split()[0]
    steal_before = steal_s()
    with tempfile.TemporaryDirectory() as tmp:
        user = Path(tmp) / 'realtime.yaml'
        user.write_text('/**:\n  ros__parameters:\n    mode: realtime\n')
        proc = subprocess.run(['ros2', 'run', 'halfcar_bringup', 'run_graph.sh', '--controller',
                               opts.controller, '--road', opts.road, '--duration',
                               str(opts.seconds), '--params', str(user), '--out',
                               f'{tmp}/out'], env=env, capture_output=True, text=True)
        text = proc.stdout + proc.stderr
        bags = [d for d in Path(f'{tmp}/out').iterdir() if d.is_dir()]
        got = stamps(bags[0]) if bags else {}
    late, stale = count(text, 'late ticks'), count(text, 'stale after start')
    missing, trips = count(text, 'missing road'), text.count('WATCHDOG at')
    print(f'realtime {opts.controller} on {opts.road}, {opts.seconds:g} s, recorder on; exit '
          f'{proc.returncode}; load {load_before} before, '
          f'{Path("/proc/loadavg").read_text().split()[0]} after; CPU time stolen by the '
          f'hypervisor during the run {steal_s() - steal_before:.2f} s (both cores)')
    lateness = re.findall(r'tick lateness: [^\n]*', text)
    if lateness:
        print(lateness[-1])
    print(f'late ticks        {late:>6} = {100 * late / n:6.2f} % of {n}  (target <= 1 %: '
          f'ratio {late / n / 0.01:5.2f}); of them held for their answer '
          f'{count(text, "held ticks")}')
    print(f'stale after 20 ms {stale:>6}  (target 0); all stale {count(text, "stale commands")}')
    print(f'missing road      {missing:>6}  (target 0); watchdog trips {trips} (target 0)')
    plant = set(got.get('/halfcar/state', []))
    for topic, s in sorted(got.items()):
        dup = len(s) - len(set(s))
        print(f'bag {topic:<32} {len(s):>6} messages / {n}  duplicates {dup}')
    print('road stamps == plant stamps:', set(got.get('/halfcar/road/profile', [])) == plant)
    if proc.returncode:
        print(text[-3000:])
    return proc.returncode


if __name__ == '__main__':
    sys.exit(main())
