"""Per-message callback work of plant_node and mfaflc_node, as distributions (needs ROS 2 Jazzy).

    python benchmarks/bench_ros_callbacks.py [--seconds S] [--road R]

Road, mfaflc controller and plant run lockstep in this process on one `LeanLoop`,
which times every callback body (from the message taken to the callback's return).
Printed per callback: median, p99 and max [us], and the ratio of median and p99 to the
targets (50 us median, 200 us p99; a ratio <= 1 meets them).  The plant's
``actuator/force`` callback is the whole step: gate, RK4, outputs and the five
publishes plus ``/clock``; it is also split into the numeric part (``Plant.step`` +
``Plant.outputs``) and the rest.  Measure on an idle machine for final numbers.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy

from halfcar_bringup.run.ros_params import run_parameters, write_parameters_file
from halfcar_controller.controller_node import ControllerNode
from halfcar_plant.lean_loop import LeanLoop
from halfcar_plant.plant_node import PlantNode
from road_profile.road_node import RoadNode

TARGET_MEDIAN_US, TARGET_P99_US = 50.0, 200.0


class Timed:
    """Wrap `obj.name` to collect its durations [s]."""

    def __init__(self, obj, name):
        self.inner = getattr(obj, name)
        self.times = []
        setattr(obj, name, self)

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = self.inner(*args, **kwargs)
        self.times.append(time.perf_counter() - t0)
        return out


def line(label, times):
    us = np.asarray(times) * 1e6
    med, p99 = np.median(us), np.percentile(us, 99)
    print(f'{label:<44} n={len(us):>6}  median {med:7.1f} us  p99 {p99:7.1f} us  '
          f'max {us.max():8.1f} us  median/50us {med / TARGET_MEDIAN_US:5.2f}  '
          f'p99/200us {p99 / TARGET_P99_US:5.2f}')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=5.0)
    p.add_argument('--road', default='sine')
    opts = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_parameters_file(Path(tmp) / 'p.yaml',
                                     run_parameters('mfaflc', opts.road, opts.seconds),
                                     '/halfcar_bench')
        rclpy.init(args=['bench', '--ros-args', '-r', '__ns:=/halfcar_bench', '--params-file',
                         str(path)], domain_id=random.randint(201, 230))
    nodes = [RoadNode(), ControllerNode('mfaflc'), PlantNode()]
    plant = nodes[-1]
    ctrl_update = Timed(nodes[1].core, 'update')
    step, outputs = Timed(plant.plant, 'step'), Timed(plant.plant, 'outputs')
    timings: dict[str, list] = {}
    loop = LeanLoop(nodes, timings)
    t0 = time.perf_counter()
    while not plant.done:
        loop.spin_once(min(plant.poll(time.monotonic()), 0.05))
    wall = time.perf_counter() - t0
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
    print(f'lockstep, mfaflc, {opts.road}: {plant.plant.k} steps in {wall:.2f} s wall '
          f'({plant.plant.k / wall:.0f} steps/s, one process, startup included)')
    ns = '/halfcar_bench/'
    line('plant_node  actuator/force (whole step)', timings[ns + 'actuator/force'])
    line('  of which Plant.step + Plant.outputs', np.add(step.times, outputs.times[1:] +
                                                         [0.0])[:len(step.times)])
    line('plant_node  road/profile', timings[ns + 'road/profile'])
    line('mfaflc_node body/corners', timings[ns + 'body/corners'])
    line('mfaflc_node suspension/deflection (answers)', timings[ns + 'suspension/deflection'])
    line('  of which MFAFLC update', ctrl_update.times)
    line('road_node   /clock', timings['/clock'])
    return 0


if __name__ == '__main__':
    sys.exit(main())
