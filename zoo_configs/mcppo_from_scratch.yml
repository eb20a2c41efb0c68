# MultiCriticPPO learning the fleets from scratch: no expert, no cloning, no scripted action anywhere.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0 --conf-file zoo_configs/mcppo_from_scratch.yml
# Grid:     python -m sb3_multicritic.experiments run --conf-file zoo_configs/mcppo_from_scratch.yml --root results/scratch
# The same recipe serves every critic mode (critic single / hybrid / multi is the only change in the grid) and every
# fleet size (n_drones through --env-kwargs or the grid).
#
# 4-drone navigation on the batched env, evaluated on the Bullet env (python -m sb3_multicritic.evaluation MODEL --env
# quad_envs/MultiQuadNav-v0 --env-kwargs n_drones:4 observe_neighbors:3 --episodes 100; --batched plays the same
# episodes at once): a shared actor over the drones' slots, collision_mode remove while training, the bound loss
# (without it 15-20% of the action means leave [-1, 1] and the policy settles on straight flights), 80% of the
# training episodes head-on (swap_probability), a collision margin while training (collision_margin: the drones learn
# to pass 0.26 m apart, the task counts 0.2 m) and 10 epochs per rollout. It trains in float32 on any CPU, as every
# published recipe does (mixed_precision=True in policy_kwargs is a user's opt-in, 1.3x the training steps/s on a CPU
# with AMX; the local grid, docs/results/paper/, trained with it, and its runs record which precision each had).
# Measured in float32 (one core, about 3,800 training steps/s as SB3's time/fps with two runs side by side, 6M steps
# in about 27 min), drones at target / episodes with a collision at 6M steps over the 100 evaluation episodes: seed 0
# 91.7% / 5%, seed 1 93.8% / 5%, seed 2 91.2% / 8%, seed 3 94.0% / 5% (the bar, 90% / 5%, met on three seeds of
# four); over 1,000 episodes 92.3% / 5.4%, 93.0% / 5.6%, 90.8% / 7.0%, 92.1% / 5.9%. With mixed_precision (about
# 4,900 steps/s side by side, 6M in 20 min): seeds 1 and 2 90.2% / 6% and 95.8% / 5%, over 1,000 episodes 91.0% /
# 6.5% and 92.6% / 7.0%; the local grid's n = 4 multi cells are this entry on seeds 0-4. The previous entry (5
# epochs, no margin) collided in 12.0% and 9.6% of 1,000 episodes (seeds 1 and 2); the margin alone gives 7.5% and
# 6.7%, 10 epochs alone 10.0% and 9.3%, a deep-sets neighbour encoder 13.1% and 10.9%. Every variant measured:
# docs/results/from_scratch_runs.json.
quad_envs/MultiQuadNav-v0:
  n_envs: 64
  n_timesteps: !!float 6e6
  vectorization_mode: vector_entry_point
  info_keys: [is_success]  # the per-env info dicts: SB3 reads is_success; the trainer and the rates read the arrays
  policy: 'MlpPolicy'
  policy_kwargs: "dict(shared_actor=True, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_kwargs:
    observe_neighbors: 3
    proximity_horizon: 0.6
    proximity_penalty: 2.0
    collision_mode: remove
    swap_probability: 0.8
    collision_margin: 0.06  # training only: collisions counted from 0.26 m (the task's 0.2 m in evaluation)
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  bound_coef: 0.1
  critic: multi
