"""`HalfCarEnv`: the half-car ECU as a Gymnasium environment (``halfcar/HalfCar-v0``).

Observation: what the ECU measures (SPEC section 2, `Measurement`), ten float64 values
``[z1, z2, y1, y2, z1'', z2'', d1, d2, d1', d2']`` (body corner heights [m], their rates
[m/s] and accelerations [m/s^2], suspension deflections [m] and rates [m/s]) at t_k.
Action: the forces ``[u1, u2]`` [N] in ``Box(-force_limit, force_limit)``; the plant's
command gate clamps again, as in the graph.  One step = one control step (1 ms), with
the causality of the embedded graph (`core`).

Reward of step k (docs/gym.md): ``r_k = -a_w(t_k+1)^2`` [m^2/s^4], a_w the Wk-weighted
heave acceleration (ISO 2631-1, the streaming filter of the metric), so the episode
mean of ``-r`` is the squared Wk RMS of the run.  A limit broken at t_k+1 (|deflection|
> deflection_limit, or |dynamic tyre load| > static load: the wheel lifts) ends the
episode (``terminated``) with ``-limit_penalty`` for every step left, so ending early
never pays.  The end of the case is ``truncated``.

Episodes are cases: a preset road (bump, sine, random) on a vehicle (the nominal car, or
the paper's six-car mass grid with ``vehicle_grid=True``), drawn by ``reset(seed=...)``
from the environment's generator, which also draws the random road's seed.
``reset(options={'case': 'random', 'road_seed': 3, 'vehicle': 5})`` picks one.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np

from halfcar_controller.base import MEASUREMENT_SIZE

from halfcar_gym.core import OBS_SLICE, CarState, default_cases, make_case, seeded, vehicles

LIMIT_PENALTY = 10.0
"""Default cost of each step left after a broken limit [m^2/s^4]: a_w = 3.2 m/s^2, beyond
ISO 2631-1's "extremely uncomfortable" (> 2 m/s^2)."""

ROAD_SEEDS = 1_000_000
"""Random-road seeds are drawn from 1 .. ROAD_SEEDS."""


class HalfCarEnv(gym.Env):
    """The half-car under one ECU (module docstring).

    Parameters
    ----------
    cases : sequence of str
        Preset roads the episodes draw from (default all: bump, sine, random).
    vehicle_grid : bool
        Draw the vehicle from the paper's mass grid (six cars) instead of the nominal car.
    duration : float, optional
        Episode length [s] (default: each preset's).
    sources : sequence of per-node overrides
        As ``--params``/``--set`` of ``halfcar run`` (e.g. ``[{'plant_node': {...}}]``).
    limit_penalty : float
        Cost of each step left after a broken limit [m^2/s^4].
    """

    metadata = {'render_modes': []}

    def __init__(self, cases: Sequence[str] | None = None, vehicle_grid: bool = False,
                 duration: float | None = None, sources: Sequence = (),
                 limit_penalty: float = LIMIT_PENALTY):
        self.cases = tuple(cases) if cases is not None else default_cases()
        self.vehicles = vehicles(vehicle_grid)
        self.duration = duration
        self.sources = list(sources)
        if not (np.isfinite(limit_penalty) and limit_penalty >= 0.0):
            raise ValueError(f'limit_penalty = {limit_penalty!r}: expected a finite number >= 0')
        self.limit_penalty = float(limit_penalty)
        probe = make_case(self.cases[0], None, None, duration, self.sources)
        for name in self.cases[1:]:
            make_case(name, None, None, duration, self.sources)
        lim = float(probe.spec.nodes['plant_node']['force_limit'])
        self.action_space = gym.spaces.Box(-lim, lim, (2,), np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (MEASUREMENT_SIZE,),
                                                np.float64)
        self.car: CarState | None = None

    def draw_case(self, options: dict | None):
        """The case of the next episode: from `options`, else drawn from `np_random`."""
        o = dict(options or {})
        road = o.get('case', self.cases[int(self.np_random.integers(len(self.cases)))])
        if road not in self.cases:
            raise ValueError(f'case {road!r} is not one of this environment\'s: '
                             f'{", ".join(self.cases)}')
        vi = o.get('vehicle', int(self.np_random.integers(len(self.vehicles))))
        if not (isinstance(vi, int) and 0 <= vi < len(self.vehicles)):
            raise ValueError(f'vehicle {vi!r}: expected an index 0 to {len(self.vehicles) - 1}')
        seed = o.get('road_seed', int(self.np_random.integers(1, ROAD_SEEDS + 1)))
        return make_case(road, self.vehicles[vi], seed if seeded(road) else None,
                         self.duration, self.sources)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: the outputs at t_0 and ``info`` (case, t)."""
        super().reset(seed=seed)
        self.car = CarState(self.draw_case(options))
        return self._obs(), self._info(0.0, 0.0, 0.0)

    def _obs(self) -> np.ndarray:
        return self.car.out[OBS_SLICE].copy()

    def _info(self, u1: float, u2: float, a_w: float, d: float | None = None,
              f: float | None = None) -> dict[str, Any]:
        car = self.car
        if d is None:
            d, f = car.limits()
        return {'case': car.case.name, 't': car.k * car.dt, 'force': np.array([u1, u2]),
                'heave_acc': float(car.out[0]), 'pitch_acc': float(car.out[1]),
                'wk_heave_acc': float(a_w), 'deflection_ratio': d, 'tyre_load_ratio': f}

    def step(self, action):
        """Apply `action` [N] for one control step; see the module docstring."""
        car = self.car
        if car is None or car.k >= car.n:
            raise RuntimeError('step() before reset() or after the episode ended')
        u1, u2, a_w = car.step(np.asarray(action, dtype=float).reshape(2))
        reward = -a_w * a_w
        d, f = car.limits()
        terminated = d > 1.0 or f > 1.0
        if terminated:
            reward -= self.limit_penalty * (car.n - car.k)
        truncated = not terminated and car.k >= car.n
        if terminated:
            car.n = car.k   # no step after a broken limit
        return self._obs(), float(reward), bool(terminated), bool(truncated), \
            self._info(u1, u2, a_w, d, f)
