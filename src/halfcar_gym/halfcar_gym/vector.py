"""`HalfCarVectorEnv`: N half-cars stepped together, one compiled call per step.

The same step, reward and terminations as `env.HalfCarEnv` (each car is that
environment bit for bit: tests/test_gym.py), with the cars' arrays stacked and stepped
by `core.cars_step`.  Autoreset is Gymnasium's next-step mode: the step after a car's
episode ended resets that car (its action is ignored, its reward 0).  Each car draws its
cases from its own generator, seeded from ``reset(seed=...)``.  The batched core of the
embedded graph may later take `cars_step`'s place.
"""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from halfcar_plant.model import NOUTPUTS, NSTATES

from halfcar_gym.core import OBS_SLICE, CarState, cars_step
from halfcar_gym.env import LIMIT_PENALTY, HalfCarEnv

MAX_CARS = 100_000


class HalfCarVectorEnv(VectorEnv):
    """`num_envs` cars of `HalfCarEnv(**kwargs)` stepped together (module docstring)."""

    metadata = {'autoreset_mode': AutoresetMode.NEXT_STEP, 'render_modes': []}

    def __init__(self, num_envs: int = 8, cases: Sequence[str] | None = None,
                 vehicle_grid: bool = False, duration: float | None = None,
                 sources: Sequence = (), limit_penalty: float = LIMIT_PENALTY, **_):
        if not (isinstance(num_envs, int) and 1 <= num_envs <= MAX_CARS):
            raise ValueError(f'num_envs = {num_envs!r}: expected an integer 1 to {MAX_CARS}')
        self.num_envs = num_envs
        self.envs = [HalfCarEnv(cases, vehicle_grid, duration, sources, limit_penalty)
                     for _ in range(num_envs)]   # each draws its own cases
        one = self.envs[0]
        self.single_observation_space = one.observation_space
        self.single_action_space = one.action_space
        self.observation_space = batch_space(one.observation_space, num_envs)
        self.action_space = batch_space(one.action_space, num_envs)
        self.limit_penalty = one.limit_penalty
        self._cars: list[CarState | None] = [None] * num_envs
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._k = np.full(num_envs, -1, dtype=np.int64)
        self._n = np.zeros(num_envs, dtype=np.int64)

    def _allocate(self, cars: list[CarState]) -> None:
        n = self.num_envs
        car = cars[0]
        steps = max(c.n for c in cars)
        self._x = np.empty((n, NSTATES))
        self._u = np.empty((n, 2))
        self._g = np.empty((n, car.g.shape[0]))
        self._c = np.empty((n, car.c.shape[0]))
        self._road = np.zeros((n, steps + 1, 4))
        self._zi = np.empty((n,) + car.zi.shape)
        self._out = np.empty((n, NOUTPUTS))
        self._force = np.zeros((n, 2))
        self._timeout = np.empty(n)
        self._lim = np.empty(n)
        self._static = np.empty((n, 2))
        self._dlim = np.empty(n)
        self._ratios = np.zeros((n, 2))
        self._obs = np.empty((n, OBS_SLICE.stop - OBS_SLICE.start))
        self._reward = np.zeros(n)
        self._term = np.zeros(n, dtype=np.bool_)
        self._trunc = np.zeros(n, dtype=np.bool_)
        self._sos = car.sos
        self._scratch = np.empty(2)
        self._w = np.empty(4)
        self._xn = np.empty(NSTATES)
        self._stages = np.empty((4, NSTATES))

    def _load(self, i: int, car: CarState) -> None:
        if car.n + 1 > self._road.shape[1]:
            grown = np.zeros((self.num_envs, car.n + 1, 4))
            grown[:, :self._road.shape[1]] = self._road
            self._road = grown
        self._cars[i] = car
        self._x[i], self._u[i], self._g[i], self._c[i] = car.x, car.u_applied, car.g, car.c
        self._road[i, :car.n + 1] = car.road
        self._zi[i], self._out[i] = car.zi, car.out
        self._timeout[i], self._lim[i] = car.timeout, car.lim
        self._static[i], self._dlim[i] = car.static, car.deflection_limit
        self._k[i], self._n[i] = 0, car.n

    def _new_car(self, i: int, seed=None, options=None) -> CarState:
        env = self.envs[i]
        gym.Env.reset(env, seed=seed)
        return CarState(env.draw_case(options))

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Start every car's episode; `seed` an int (car i gets seed + i) or one per car."""
        seeds = ([None] * self.num_envs if seed is None else
                 [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else
                 list(seed))
        if len(seeds) != self.num_envs:
            raise ValueError(f'reset(seed=...): {len(seeds)} seeds for {self.num_envs} cars')
        cars = [self._new_car(i, s, options) for i, s in enumerate(seeds)]
        self._allocate(cars)
        for i, car in enumerate(cars):
            self._load(i, car)
        self._autoreset[:] = False
        self._obs[:] = self._out[:, OBS_SLICE]
        return self._obs.copy(), {}

    def step(self, actions):
        """One control step of every car (a car whose episode ended is reset instead)."""
        actions = np.ascontiguousarray(actions, dtype=float).reshape(self.num_envs, 2)
        again = np.flatnonzero(self._autoreset)
        cars_step(self._x, self._u, self._g, self._c, self._road, self._k, self._n,
                  self._cars[0].dt, self._timeout, self._lim, actions, self._out, self._force,
                  self._sos, self._zi, self._scratch, self._static, self._dlim,
                  self.limit_penalty, self._autoreset, self._obs, self._reward, self._term,
                  self._trunc, self._ratios, self._w, self._xn, self._stages)
        for i in again.tolist():
            self._load(i, self._new_car(i))
            self._obs[i] = self._out[i, OBS_SLICE]
        np.logical_or(self._term, self._trunc, out=self._autoreset)
        return (self._obs.copy(), self._reward.copy(), self._term.copy(), self._trunc.copy(),
                {'deflection_ratio': self._ratios[:, 0].copy(),
                 'tyre_load_ratio': self._ratios[:, 1].copy(), 'force': self._force.copy()})
