"""The environment's step as a compiled kernel, and the cases its episodes are.

One environment step is one control step of the embedded graph (`run.graph.run_block`),
cut where the controller sits: the agent has the outputs at t_k, answers u_k, and
`env_step` does the rest of that step and the start of the next, with the same kernels
in the same order:

    command gate (gate_accept, gate_command) -> u applied, clamped -> RK4 over
    [t_k, t_k+1] with the road sample of t_k held -> outputs at t_k+1 (outputs_into,
    with the force of step k and the road sample of t_k+1)

so an episode driven by a registry controller is the run of ``halfcar run`` bit for bit
(tests/test_gym.py).  `cars_step` steps N cars in one compiled call (the vector
environment).  The reward's Wk weighting streams through the same biquads as the metric
(`metrics.stream.wk_sos`).  docs/gym.md derives the reward and the terminations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from halfcar_plant.integrators import rk4_halfcar_into
from halfcar_plant.jit import kernel
from halfcar_plant.model import NOUTPUTS, NSTATES, outputs_into
from halfcar_plant.plant import CommandGate, gate_accept, gate_command

from halfcar_bringup.metrics.compute import WK_PARAMS
from halfcar_bringup.metrics.weighting import sos_filter_into, wk_sos
from halfcar_bringup.run.presets import PRESETS, VEHICLE_GRID
from halfcar_bringup.run.spec import RunSpec

OBS_SLICE = slice(2, 12)
"""The measurement (SPEC section 2, `Measurement`) inside the flat outputs (the deflections
at 8:10, the dynamic tyre loads at 14:16: `model.OUTPUT_NAMES`)."""


@kernel
def wk_sample(sos, zi, a, scratch):
    """The next Wk-weighted sample of heave acceleration `a` (filter state `zi` advanced)."""
    scratch[0] = a
    sos_filter_into(sos, zi, scratch[0:1], scratch[1:2])
    return scratch[1]


@kernel
def env_step(x, u_applied, g, c, road, k, dt, timeout, lim, action, out, w, xn, stages):
    """Step k -> k+1 of one car under `action` (module docstring); `out` gets the outputs
    at t_k+1.  Returns the applied force pair as floats ``(u1, u2)`` (after gate and
    watchdog: what the plant integrated).  `road` has a row for t_k+1."""
    t = k * dt
    gate_accept(g, action[0], action[1], t, lim)
    stale, _ = gate_command(g, t, timeout)
    u1 = 0.0 if stale else g[0]
    u2 = 0.0 if stale else g[1]
    u_applied[0] = min(max(u1, -lim), lim)
    u_applied[1] = min(max(u2, -lim), lim)
    w[0] = u_applied[0]
    w[1] = u_applied[1]
    w[2] = road[k, 0]
    w[3] = road[k, 1]
    rk4_halfcar_into(x, w, c, dt, xn, stages)
    for j in range(x.shape[0]):
        x[j] = xn[j]
    w[2] = road[k + 1, 0]
    w[3] = road[k + 1, 1]
    outputs_into(x, w, c, out)
    return u1, u2


@kernel
def first_outputs(x, u_applied, c, road, out, w):
    """The outputs at t_0 (the car at rest, the force of no step yet)."""
    w[0] = u_applied[0]
    w[1] = u_applied[1]
    w[2] = road[0, 0]
    w[3] = road[0, 1]
    outputs_into(x, w, c, out)


@kernel
def limit_ratios(out, static, deflection_limit):
    """(worst |deflection| / limit, worst |dynamic tyre load| / static load) of `out`."""
    d = max(abs(out[8]), abs(out[9])) / deflection_limit
    f = max(abs(out[14]) / static[0], abs(out[15]) / static[1])
    return d, f


@kernel(nogil=True)
def cars_step(x, u_applied, g, c, road, k, n, dt, timeout, lim, action, out, force, sos, zi,
              scratch, static, dlim, penalty, skip, obs, reward, terminated, truncated,
              ratios, w, xn, stages):
    """`env_step` of every car i but those with ``skip[i]`` (left alone, reward 0): its
    step count ``k[i]`` advanced, its observation, reward, termination, truncation and
    limit ratios written (the rules of `env.HalfCarEnv.step`, in one compiled pass)."""
    for i in range(x.shape[0]):
        terminated[i] = False
        truncated[i] = False
        reward[i] = 0.0
        if skip[i]:
            continue
        u1, u2 = env_step(x[i], u_applied[i], g[i], c[i], road[i], k[i], dt, timeout[i],
                          lim[i], action[i], out[i], w, xn, stages)
        k[i] += 1
        force[i, 0] = u1
        force[i, 1] = u2
        a_w = wk_sample(sos, zi[i], out[i, 0], scratch)
        d, f = limit_ratios(out[i], static[i], dlim[i])
        ratios[i, 0] = d
        ratios[i, 1] = f
        reward[i] = -a_w * a_w
        if d > 1.0 or f > 1.0:
            terminated[i] = True
            reward[i] -= penalty * (n[i] - k[i])
        elif k[i] >= n[i]:
            truncated[i] = True
        for j in range(obs.shape[1]):
            obs[i, j] = out[i, 2 + j]


@dataclass(frozen=True)
class Case:
    """One episode's case: a preset road on one vehicle, a road seed; `spec` validated."""

    name: str
    spec: RunSpec

    @property
    def steps(self) -> int:
        """Control steps of the episode."""
        return self.spec.steps


def make_case(road: str, vehicle: Mapping[str, Any] | None = None, seed: int | None = None,
              duration: float | None = None, sources: Sequence = ()) -> Case:
    """The case `road` (a preset) on `vehicle` (plant_node overrides), validated by the
    builder of ``halfcar run`` (`RunSpec.from_sources`); `seed` the road seed."""
    extra = [{'plant_node': dict(vehicle)}] if vehicle else []
    spec = RunSpec.from_sources('passive', road, duration, [*sources, *extra])
    if seed is not None:
        spec = spec.with_seed(int(seed))
    name = road if seed is None else f'{road}/seed{seed}'
    return Case(name, spec)


def default_cases() -> tuple[str, ...]:
    """The preset roads (the suite replaces them when it lands)."""
    return tuple(PRESETS)


def seeded(road: str) -> bool:
    """Whether preset `road` takes a road seed (the ISO 8608 random road)."""
    return PRESETS[road].road.get('profile') == 'random'


def vehicles(grid: bool) -> tuple[dict[str, Any], ...]:
    """The paper's six-car mass grid, or only the nominal car (no overrides)."""
    return tuple(VEHICLE_GRID) if grid else ({},)


class CarState:
    """The arrays of one car's episode: state, force, gate, road, the Wk filter."""

    def __init__(self, case: Case):
        road, plant, _ = case.spec.build()
        self.case = case
        self.dt = plant.dt
        self.n = case.steps
        self.c = plant.params.vector
        self.x = np.array(plant.x, dtype=float)
        self.u_applied = np.array(plant.u, dtype=float)
        gate = CommandGate(plant.params.force_limit, case.spec.command_timeout)
        self.g = gate.state
        self.timeout = gate.timeout
        self.lim = float(plant.params.force_limit)
        self.road = np.ascontiguousarray(road.sample_block(0, self.n + 1, self.dt))
        self.static = np.asarray(plant.params.static_tyre_load, dtype=float)
        self.deflection_limit = float(plant.params.deflection_limit)
        self.sos = wk_sos(self.dt, WK_PARAMS)
        self.zi = np.zeros((len(self.sos), 2))
        self.out = np.empty(NOUTPUTS)
        self.scratch = np.empty(2)
        self.w = np.empty(4)
        self.xn = np.empty(NSTATES)
        self.stages = np.empty((4, NSTATES))
        self.k = 0
        first_outputs(self.x, self.u_applied, self.c, self.road, self.out, self.w)
        wk_sample(self.sos, self.zi, self.out[0], self.scratch)   # t_0 into the filter

    def step(self, action) -> tuple[float, float, float]:
        """Advance one step under `action` (2,); ``(u1, u2, a_w)`` of it."""
        u1, u2 = env_step(self.x, self.u_applied, self.g, self.c, self.road, self.k, self.dt,
                          self.timeout, self.lim, action, self.out, self.w, self.xn,
                          self.stages)
        self.k += 1
        return u1, u2, wk_sample(self.sos, self.zi, self.out[0], self.scratch)

    def limits(self) -> tuple[float, float]:
        """(deflection ratio, tyre load ratio) of the current outputs: worst corner."""
        return limit_ratios(self.out, self.static, self.deflection_limit)
