# SB3 PPO learning the fleets from scratch: the recipe of zoo_configs/mcppo_from_scratch.yml as far as PPO has
# its settings (no expert, no cloning, no scripted action anywhere).
# Train:    python -m sb3_multicritic.zoo train --algo ppo --env quad_envs/MultiQuadNav-v0 --conf-file zoo_configs/ppo_from_scratch.yml
# The batched env, its arguments, the rollout, the minibatches, the epochs, the learning rate and the [128, 128]
# networks are the mcppo entry's; PPO has no parameter-shared actor (its MlpPolicy is one joint network), no bfloat16
# hidden layers (mixed_precision) and no bound loss, which are MultiCriticPPO's. The fair single-critic arm of the paper's comparison is therefore the
# mcppo entry with critic single (the grid's), which differs from its hybrid and multi arms in the critic alone.
# Measured with the mcppo entry's previous recipe (5 epochs, no collision margin; seed 0, 2M steps with the zoo launcher, 11,700 training steps/s as SB3's time/fps, sharing the 2 cores;
# then python -m sb3_multicritic.evaluation MODEL --episodes 100): 0.5% of drones at target, 3% of episodes with a
# collision, aggregated reward -14, about what the grid's single-critic arm of the mcppo entry gets at 2M steps
# (n = 4: 1%, 18). SB3 PPO with zoo_configs/ppo.yml's recipe (8 envs, 10 epochs of 512-step minibatches: 8 times the
# gradient steps per sample) reaches 84.8% at 2M steps: this recipe, developed on the multi critic, is too
# sample-hungry for a single critic at that budget. Not measured at its own budget (6M).
quad_envs/MultiQuadNav-v0:
  n_envs: 64
  n_timesteps: !!float 6e6
  vectorization_mode: vector_entry_point
  info_keys: [is_success]  # the per-env info dicts: SB3 reads is_success; the trainer and the rates read the arrays
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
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
