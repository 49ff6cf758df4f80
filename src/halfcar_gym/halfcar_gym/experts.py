"""The registry's controllers as policies of the environment (MFAFLC as the expert).

`ControllerPolicy` runs a controller's compiled law (the graph's own dispatch,
`run.graph.controller_step`) on the environment's observation: the observation is the
flat measurement the law takes, so ``policy(obs)`` is the force the controller would
command in the embedded graph at that step.  `rollout` drives one episode with any
policy (a callable obs -> action) and keeps its samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from halfcar_bringup.run.graph import controller_step
from halfcar_bringup.run.spec import RunSpec


class ControllerPolicy:
    """Registry controller `name` (its parameters from `sources`) as a policy obs -> u [N].

    `dt` is the control step [s]; call `reset` at the start of every episode (the
    controller's observers and integrators start again from zero).
    """

    def __init__(self, name: str, sources: Sequence = (), dt: float = 1.0e-3):
        spec = RunSpec.from_sources(name, 'bump', None, list(sources))
        self.name = name
        self.dt = float(dt)
        self.core = spec.entry.factory(spec.controller_values)
        self.reset()

    def reset(self) -> None:
        """Fresh controller state."""
        self.core.reset()
        self.kind, self.p, self.s = self.core.kernel_args(self.dt)
        self.u = np.empty(2)

    def __call__(self, obs) -> np.ndarray:
        """The saturated force [N] (2,) the controller answers to measurement `obs` (10,)."""
        controller_step(self.kind, self.p, self.s, np.ascontiguousarray(obs, dtype=float),
                        self.dt, self.u)
        return self.u.copy()


@dataclass
class Episode:
    """One episode's samples: observations at t_0..t_n, actions, rewards, infos."""

    observations: np.ndarray
    """(n + 1, 10): the measurement at t_0 .. t_n"""
    actions: np.ndarray
    """(n, 2) [N]"""
    rewards: np.ndarray
    """(n,)"""
    forces: np.ndarray
    """(n, 2) [N]: the force the plant integrated (after the gate)"""
    terminated: bool
    case: str
    infos: list[dict[str, Any]]

    @property
    def ret(self) -> float:
        """The sum of the rewards."""
        return float(np.sum(self.rewards))


def rollout(env, policy: Callable[[np.ndarray], np.ndarray], seed: int | None = None,
            options: dict | None = None, keep_infos: bool = False) -> Episode:
    """Drive one episode of `env` with `policy` (``reset`` called if it has one)."""
    if hasattr(policy, 'reset'):
        policy.reset()
    obs, info = env.reset(seed=seed, options=options)
    observations, actions, rewards, forces, infos = [obs], [], [], [], []
    done = terminated = False
    while not done:
        a = np.asarray(policy(obs), dtype=float)
        obs, r, terminated, truncated, info = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(r)
        forces.append(info['force'])
        if keep_infos:
            infos.append(info)
        done = terminated or truncated
    return Episode(np.array(observations), np.array(actions), np.array(rewards),
                   np.array(forces), bool(terminated), info['case'], infos)
