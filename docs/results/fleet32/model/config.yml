!!python/object/apply:collections.OrderedDict
- - - batch_size
    - 2048
  - - bound_coef
    - 0.1
  - - critic
    - shared
  - - env_kwargs
    - collision_margin: 0.06
      collision_mode: remove
      n_drones: 32
      observe_neighbors: 3
      proximity_horizon: 0.6
      proximity_penalty: 2.0
      swap_probability: 0.8
  - - gae_lambda
    - 0.95
  - - gamma
    - 0.99
  - - info_keys
    - - is_success
  - - learning_rate
    - 0.0003
  - - n_envs
    - 64
  - - n_epochs
    - 10
  - - n_steps
    - 128
  - - n_timesteps
    - 3000000.0
  - - policy
    - MlpPolicy
  - - policy_kwargs
    - dict(shared_actor=True, net_arch=dict(pi=[128, 128], vf=[128, 128]), fast_tanh=True,
      slot_chunk_rows=1024)
  - - vectorization_mode
    - vector_entry_point
