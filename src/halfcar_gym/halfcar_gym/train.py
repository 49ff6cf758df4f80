"""A small trainer: CMA-ES (`cma`) over a linear policy, evaluated through ``run``.

The policy is ``u = clip(W x + b)`` on the normalised measurement x = m / `SCALE`
(`halfcar_controller.policy`); its 22 numbers start at zero (the passive car).  A
candidate is written as a policy file and run, as ``halfcar run --controller policy``
would run it, on every training case (the preset roads on the given cars); its fitness is

    f = mean over cases of  WkRMS(policy) / WkRMS(passive)           if every limit holds
    f = 2 + (max over cases and limits of ratio) - margin             otherwise

(lexicographic: any infeasible candidate ranks behind every feasible one, and among
infeasible ones the smaller violation ranks first; the comfort never trades against a
limit).  The limits are tyre_load_ratio < margin, deflection_ratio < margin per corner
(``--margin``, default 1); ``--seeds N`` runs the random road on seeds 1..N.  Runs go
through the executor of ``halfcar sweep`` (threads of this process).  docs/gym.md has
the four commands that made the committed policy, each from the last, and its numbers.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path
from typing import Sequence

import cma
import numpy as np

from halfcar_bringup.run.executors import open_executor
from halfcar_bringup.run.presets import PRESETS, VEHICLE_GRID
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller.base import MEASUREMENT_SIZE
from halfcar_controller.policy import load_policy, save_policy

SCALE = np.array([0.05, 0.05, 0.5, 0.5, 5.0, 5.0, 0.05, 0.05, 0.5, 0.5])
"""Normalisation of the measurement: 5 cm, 0.5 m/s, 5 m/s^2 (the order of the bump's
peaks); the policy's weights are then newtons per such unit."""

COMFORT = 'heave_acc_wk_rms_mps2'
LIMITS = ('tyre_load_ratio_front', 'tyre_load_ratio_rear', 'deflection_ratio_front',
          'deflection_ratio_rear')
NPARAM = 2 * MEASUREMENT_SIZE + 2


def unpack(theta) -> tuple[np.ndarray, np.ndarray]:
    """(W (2, 10), b (2,)) of the flat parameter vector `theta` (22,)."""
    theta = np.asarray(theta, dtype=float)
    return theta[:2 * MEASUREMENT_SIZE].reshape(2, MEASUREMENT_SIZE), theta[-2:]


def training_cases(vehicles: Sequence[dict], seeds: Sequence[int] = (1,)
                   ) -> list[tuple[str, dict, int | None]]:
    """(road, plant overrides, road seed) of every preset on every car of `vehicles`, the
    random road once per seed of `seeds`."""
    return [(road, v, seed) for road in PRESETS for v in vehicles
            for seed in (seeds if road == 'random' else (None,))]


def case_spec(controller: str, case, extra: Sequence = ()) -> RunSpec:
    """The run of `controller` on training case `case` (`training_cases`)."""
    road, v, seed = case
    spec = RunSpec.from_sources(controller, road, None, [{'plant_node': dict(v)}, *extra])
    return spec if seed is None else spec.with_seed(seed)


def fitness(metrics: list[dict], passive: list[dict], margin: float = 1.0) -> float:
    """The lexicographic fitness of the module docstring (lower is better); `margin` < 1
    asks every limit ratio to stay below it (a margin for roads not trained on)."""
    worst = max(m[k] for m in metrics for k in LIMITS)
    if worst >= margin or not np.isfinite(worst):
        return 2.0 + (worst - margin if np.isfinite(worst) else 1e9)
    return float(np.mean([m[COMFORT] / p[COMFORT] for m, p in zip(metrics, passive)]))


def evaluate(policy_file: str, cases, executor) -> list[dict]:
    """The metrics of the policy file on every case (in case order)."""
    specs = [case_spec('policy', c, [{'policy_node': {'policy_file': policy_file}}])
             for c in cases]
    got = dict(executor.map_unordered(lambda i: run(specs[i], Sinks()).metrics,
                                      range(len(specs))))
    return [got[i] for i in range(len(specs))]


def initial(path: str | None) -> np.ndarray:
    """The flat parameters of linear policy file `path` (None: zeros, the passive car)."""
    if path is None:
        return np.zeros(NPARAM)
    arrays = load_policy(path)
    if 'W' not in arrays or not np.array_equal(arrays['scale'], SCALE) or np.any(
            arrays['mean'] != 0.0):
        raise ValueError(f'--init {path}: expected a linear policy of this trainer '
                         '(mean 0, its SCALE)')
    return np.concatenate([arrays['W'].ravel(), arrays['b']])


def train(out: Path, generations: int, popsize: int, sigma: float, seed: int,
          vehicles: Sequence[dict], workers: int = 2, init: str | None = None,
          seeds: Sequence[int] = (1,), margin: float = 1.0,
          log=print) -> tuple[np.ndarray, float]:
    """Run CMA-ES from `init` (a policy file, or zeros); write the best feasible policy
    seen to `out` (`init` itself if none is better); ``(theta, fitness)``."""
    cases = training_cases(vehicles, seeds)
    x0 = initial(init)
    best, best_f = x0, math.inf
    with open_executor(workers) as executor, tempfile.TemporaryDirectory() as tmp:
        passive = [run(case_spec('passive', c), Sinks()).metrics for c in cases]
        with tempfile.NamedTemporaryFile(suffix='.npz', dir=tmp, delete=False) as f:
            save_policy(f.name, np.zeros(MEASUREMENT_SIZE), SCALE, *unpack(x0))
            best_f = fitness(evaluate(f.name, cases, executor), passive, margin)
        log(f'start: fitness {best_f:.4f}')
        es = cma.CMAEvolutionStrategy(x0, sigma,
                                      {'popsize': popsize, 'seed': seed, 'verbose': -9})
        for g in range(generations):
            thetas = es.ask()
            fs = []
            for j, theta in enumerate(thetas):
                path = Path(tmp) / f'c{j}.npz'
                save_policy(path, np.zeros(MEASUREMENT_SIZE), SCALE, *unpack(theta))
                fs.append(fitness(evaluate(str(path), cases, executor), passive, margin))
            es.tell(thetas, fs)
            j = int(np.argmin(fs))
            if fs[j] < best_f:
                best, best_f = np.array(thetas[j]), fs[j]
            log(f'generation {g + 1}/{generations}: best {min(fs):.4f}, best so far '
                f'{best_f:.4f}')
    save_policy(out, np.zeros(MEASUREMENT_SIZE), SCALE, *unpack(best))
    return best, best_f


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m halfcar_gym.train``: train and write a linear policy file."""
    p = argparse.ArgumentParser(prog='python -m halfcar_gym.train', description=__doc__
                                .split('\n')[0])
    p.add_argument('--out', required=True, help='policy file to write (.npz)')
    p.add_argument('--generations', type=int, default=30)
    p.add_argument('--popsize', type=int, default=12)
    p.add_argument('--sigma', type=float, default=100.0, help='initial step [N per unit]')
    p.add_argument('--init', help='start from this linear policy file (default: zeros)')
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--grid', action='store_true', help='train on the six-car mass grid '
                   '(default: the nominal car)')
    p.add_argument('--seeds', type=int, default=1, help='random-road seeds 1 to N '
                   '(default 1: the preset)')
    p.add_argument('--margin', type=float, default=1.0, help='limit ratios must stay below '
                   'this (default 1: the limits themselves)')
    p.add_argument('--workers', type=int, default=2)
    a = p.parse_args(argv)
    if a.generations < 1 or a.popsize < 2 or not a.sigma > 0 or a.seeds < 1 or not (
            0.0 < a.margin <= 1.0):
        p.error('expected --generations >= 1, --popsize >= 2, --sigma > 0, --seeds >= 1, '
                '0 < --margin <= 1')
    _, f = train(Path(a.out), a.generations, a.popsize, a.sigma, a.seed,
                 VEHICLE_GRID if a.grid else ({},), a.workers, a.init, range(1, a.seeds + 1),
                 a.margin)
    print(f'{a.out}: fitness {f:.4f} (mean Wk RMS heave acceleration / passive)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
