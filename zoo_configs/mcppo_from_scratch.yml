# MultiCriticPPO learning the fleets from scratch: no expert, no cloning, no scripted action anywhere.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0 --conf-file zoo_configs/mcppo_from_scratch.yml
# Grid:     python -m sb3_multicritic.experiments run --conf-file zoo_configs/mcppo_from_scratch.yml --root results/scratch
# The same recipe serves every critic mode (critic single / hybrid / multi is the only change in the grid) and every
# fleet size (n_drones through --env-kwargs or the grid).
#
# 4-drone navigation on the batched env, evaluated on the Bullet env (python -m sb3_multicritic.evaluation MODEL --env
# quad_envs/MultiQuadNav-v0 --env-kwargs n_drones:4 observe_neighbors:3 --episodes 100): a shared actor over the
# drones' slots, collision_mode remove while training, the bound loss (without it 15-20% of the action means leave
# [-1, 1] and the policy settles on straight flights), 80% of the training episodes head-on (swap_probability).
# Measured (one core, 4,700-5,500 training steps/s as SB3's time/fps, 6M steps in 19-22 min), drones at target / episodes with a
# collision at 6M steps: seed 0 96.3% / 5%, seed 1 92.2% / 11%, seed 2 91.0% / 16% (at 5M: 88.5% / 8%, 86.8% / 12%,
# 86.3% / 15%). The at-target bar (90%) is met on all three seeds, the collision bar (5%) on seed 0 only; 12M
# steps do not meet it either (seeds 1 and 2: 91.7% / 6%, 88.5% / 13%), nor 256 envs x 32 steps for 12M (seeds 0
# and 1: 89.0% / 8%, 92.2% / 9%), nor 10 epochs (faster at first, 10-12% at 6M). Every variant measured:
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
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 3e-4
  bound_coef: 0.1
  critic: multi
