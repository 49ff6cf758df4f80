"""The half-car as a Gymnasium environment: ``gymnasium.make('halfcar/HalfCar-v0')``.

Importing this package registers the environment (`env.HalfCarEnv`) and its vector
environment (``gymnasium.make_vec('halfcar/HalfCar-v0', num_envs=N,
vectorization_mode='vector_entry_point')``: `vector.HalfCarVectorEnv`, N cars stepped
together in one compiled loop).  docs/gym.md has the observation, action, reward and
termination rules.
"""

import gymnasium

ENV_ID = 'halfcar/HalfCar-v0'

if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point='halfcar_gym.env:HalfCarEnv',
                       vector_entry_point='halfcar_gym.vector:HalfCarVectorEnv',
                       disable_env_checker=False)
