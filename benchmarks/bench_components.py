"""Cost of each per-step piece, as a ratio against a baseline measured in the same run.

    python benchmarks/bench_components.py

Baseline: building the two-element numpy array every piece returns at least once per step
(``np.array([x, y])``), the floor of any per-step Python call here. A 1 kHz node has 1000 µs.
"""

from __future__ import annotations

import timeit

import numpy as np

from halfcar_bringup.run.graph import measurement
from halfcar_controller import registry
from halfcar_plant.model import VehicleParams
from halfcar_plant.plant import CommandGate, Plant
from road_profile.factory import make_road

N = 20_000


def per_call(fn, n=N) -> float:
    return min(timeit.repeat(fn, number=n, repeat=3)) / n


def main() -> None:
    base = per_call(lambda: np.array([1.0, 2.0]))
    print(f'baseline np.array([x, y]): {base * 1e6:.2f} µs')

    def row(name, seconds):
        print(f'{name:28s} {seconds * 1e6:8.2f} µs  ratio {seconds / base:6.1f}  '
              f'({seconds * 1e3 * 100:.1f} % of a 1 ms step)')

    for kind in ('bump', 'sine', 'random'):
        road = make_road({'profile': kind, 'speed': 5.0})
        ticks = iter(np.arange(4 * N) * 1e-3)
        row(f'road.sample ({kind})', per_call(lambda: road.sample(next(ticks))))

    plant = Plant(VehicleParams())
    u, z = np.array([10.0, -10.0]), np.zeros(2)
    row('plant.outputs', per_call(lambda: plant.outputs(z)))
    row('plant.step (RK4)', per_call(lambda: plant.step(u, z)))
    gate = CommandGate(2500.0, 0.02)
    row('command gate', per_call(lambda: (gate.accept(u, 0.0), gate.command(0.0))))

    meas = measurement(plant.outputs(z))
    for name, entry in registry.CONTROLLERS.items():
        ctrl = entry.create()
        row(f'{name}.update', per_call(lambda: ctrl.update(0.0, meas, 1e-3)))


if __name__ == '__main__':
    main()
