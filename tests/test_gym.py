"""The Gymnasium environment: its API, its causality (bit for bit the graph), its reward."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import halfcar_gym
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_gym.env import HalfCarEnv
from halfcar_gym.experts import ControllerPolicy, rollout
from halfcar_gym.vector import HalfCarVectorEnv


def measured(data):
    """The run's samples as the environment's observations (n, 10)."""
    return np.concatenate([data.corner_pos, data.corner_vel, data.corner_acc,
                           data.deflection, data.deflection_rate], axis=1)


def test_gymnasium_make_and_check_env_pass():
    env = gymnasium.make(halfcar_gym.ENV_ID, duration=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UserWarning)   # the advice on unbounded/unnormalised
        check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.high.tolist() == [2500.0, 2500.0]
    assert env.observation_space.shape == (10,)


@pytest.mark.parametrize('controller,road,duration', [
    ('mfaflc', 'bump', None), ('mfaflc', 'random', 6.0), ('pid', 'sine', 2.0)])
def test_an_episode_driven_by_a_controller_is_halfcar_run_bit_for_bit(controller, road,
                                                                       duration):
    env = HalfCarEnv(duration=duration)
    ep = rollout(env, ControllerPolicy(controller),
                 options={'case': road, 'road_seed': 1, 'vehicle': 0})
    data = run(RunSpec.from_sources(controller, road, duration), Sinks(keep_data=True)).data
    assert not ep.terminated and len(ep.actions) == len(data.t)
    assert np.array_equal(ep.observations[:-1], measured(data))
    assert np.array_equal(ep.forces, data.force)
    assert np.array_equal(ep.actions, data.force)   # the controller saturates itself


def test_the_episode_reward_is_minus_the_squared_wk_rms():
    """sum_k a_w(t_k+1)^2 = n * (Wk RMS)^2 + a_w(t_n)^2 - a_w(t_0)^2, a_w(t_0) = 0 at rest."""
    env = HalfCarEnv()
    ep = rollout(env, ControllerPolicy('mfaflc'), options={'case': 'bump', 'vehicle': 0},
                 keep_infos=True)
    m = run(RunSpec.from_sources('mfaflc', 'bump'), Sinks()).metrics
    n = len(ep.rewards)
    last = ep.infos[-1]['wk_heave_acc'] ** 2
    np.testing.assert_allclose(-ep.ret - last, n * m['heave_acc_wk_rms_mps2'] ** 2, rtol=1e-9)
    assert ep.ret < 0.0


def test_a_broken_limit_terminates_with_the_penalty_of_the_steps_left():
    """2500 N on both corners pushes each wheel down by 2500 N against a static load of
    about 2744 N: the transient passes it (or the travel limit) well within the 3 s bump;
    the episode ends on the first step where a ratio exceeds 1, not before."""
    env = HalfCarEnv(limit_penalty=7.0)
    _, info = env.reset(options={'case': 'bump', 'vehicle': 0})
    k = 0
    while True:
        before = info
        _, r, terminated, truncated, info = env.step(np.array([2500.0, 2500.0]))
        k += 1
        if terminated or truncated:
            break
        assert r == -info['wk_heave_acc'] ** 2
    assert terminated and not truncated and k < 3000
    assert max(info['deflection_ratio'], info['tyre_load_ratio']) > 1.0
    assert max(before['deflection_ratio'], before['tyre_load_ratio']) <= 1.0
    assert r == pytest.approx(-info['wk_heave_acc'] ** 2 - 7.0 * (3000 - k), rel=1e-12)
    with pytest.raises(RuntimeError, match='after the episode ended'):
        env.step(np.zeros(2))


def test_reset_seed_makes_episodes_reproducible_and_draws_cases():
    env = HalfCarEnv(vehicle_grid=True, duration=0.05)
    seen = set()
    for seed in range(12):
        a = rollout(env, lambda o: np.array([100.0, -50.0]), seed=seed)
        b = rollout(env, lambda o: np.array([100.0, -50.0]), seed=seed)
        assert a.case == b.case and np.array_equal(a.observations, b.observations)
        seen.add(a.case.split('/')[0])
    assert seen == {'bump', 'sine', 'random'}
    with pytest.raises(ValueError, match="case 'cobbles' is not one of"):
        env.reset(options={'case': 'cobbles'})


def test_the_vector_env_is_n_single_envs_with_next_step_autoreset():
    n, steps = 3, 130      # episodes of 50 steps: two autoresets per car
    vec = gymnasium.make_vec(halfcar_gym.ENV_ID, num_envs=n, duration=0.05,
                             vectorization_mode='vector_entry_point')
    assert isinstance(vec.unwrapped, HalfCarVectorEnv)
    singles = [HalfCarEnv(duration=0.05) for _ in range(n)]
    obs_v, _ = vec.reset(seed=10)
    obs_s = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs_v, np.array(obs_s))
    rng = np.random.default_rng(0)
    restart = [False] * n
    for _ in range(steps):
        a = rng.uniform(-2500, 2500, (n, 2))
        obs_v, r_v, term_v, trunc_v, _ = vec.step(a)
        for i, e in enumerate(singles):
            if restart[i]:
                o, r, te, tr = e.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[i])
            restart[i] = te or tr
            assert np.array_equal(obs_v[i], o) and r_v[i] == r
            assert term_v[i] == te and trunc_v[i] == tr
    vec.close()
