"""The CMA-ES trainer: its fitness rule and one short run end to end."""

from __future__ import annotations

import numpy as np

from halfcar_controller.policy import load_policy
from halfcar_gym import train

LIMITS = dict.fromkeys(train.LIMITS, 0.5)


def test_a_broken_limit_ranks_behind_every_candidate_that_keeps_them():
    passive = [{**LIMITS, train.COMFORT: 1.0}]
    good_but_worse = train.fitness([{**LIMITS, train.COMFORT: 1.9}], passive)
    comfy_but_lifting = train.fitness([{**LIMITS, 'tyre_load_ratio_rear': 1.01,
                                        train.COMFORT: 0.1}], passive)
    worse_lifting = train.fitness([{**LIMITS, 'tyre_load_ratio_rear': 1.2,
                                    train.COMFORT: 0.1}], passive)
    assert good_but_worse == 1.9 < 2.0 < comfy_but_lifting < worse_lifting
    assert abs(comfy_but_lifting - 2.01) < 1e-12   # 2 + the violation


def test_zeros_are_the_passive_car_and_training_keeps_the_best(tmp_path):
    """Start at W = 0, b = 0 (u = 0: fitness exactly 1, the passive car on every case);
    one generation of two candidates on the bump-sine-random presets; the file written is
    the best of start and candidates."""
    out = tmp_path / 'p.npz'
    lines = []
    theta, f = train.train(out, generations=1, popsize=2, sigma=50.0, seed=1,
                           vehicles=({},), workers=1, log=lines.append)
    assert lines[0] == 'start: fitness 1.0000' and f <= 1.0
    arrays = load_policy(out)
    W, b = train.unpack(theta)
    assert np.array_equal(arrays['W'], W) and np.array_equal(arrays['b'], b)
    assert np.array_equal(arrays['scale'], train.SCALE)
