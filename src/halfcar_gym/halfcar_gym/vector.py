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

from halfcar_gym.core import DEFLECTION, OBS_SLICE, TYRE_LOAD, CarState, cars_step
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
        self._wk = np.zeros(n)
        self._timeout = np.empty(n)
        self._lim = np.empty(n)
        self._static = np.empty((n, 2))
        self._dlim = np.empty(n)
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
        return self._out[:, OBS_SLICE].copy(), {}

    def step(self, actions):
        """One control step of every car (a car whose episode ended is reset instead)."""
        actions = np.ascontiguousarray(actions, dtype=float).reshape(self.num_envs, 2)
        k = self._k.copy()
        again = np.flatnonzero(self._autoreset)
        k[again] = -1
        cars_step(self._x, self._u, self._g, self._c, self._road, k, self._cars[0].dt,
                  self._timeout, self._lim, actions, self._out, self._force, self._sos,
                  self._zi, self._scratch, self._wk, self._w, self._xn, self._stages)
        stepped = k >= 0
        self._k[stepped] += 1
        rewards = np.where(stepped, -self._wk * self._wk, 0.0)
        d = np.max(np.abs(self._out[:, DEFLECTION]), axis=1) / self._dlim
        f = np.max(np.abs(self._out[:, TYRE_LOAD]) / self._static, axis=1)
        terminated = stepped & ((d > 1.0) | (f > 1.0))
        rewards = rewards - np.where(terminated, self.limit_penalty * (self._n - self._k), 0.0)
        truncated = stepped & ~terminated & (self._k >= self._n)
        for i in again.tolist():
            self._load(i, self._new_car(i))
        self._autoreset = terminated | truncated
        return (self._out[:, OBS_SLICE].copy(), rewards, terminated, truncated,
                {'deflection_ratio': d, 'tyre_load_ratio': f, 'force': self._force.copy()})
