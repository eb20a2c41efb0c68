# MultiCriticPPO hyperparameters in rl_zoo3's format, one entry per env id.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0
# The keys are MultiCriticPPO's arguments (critic, ratio, ...) plus rl_zoo3's own (n_envs, n_timesteps,
# normalize, policy_kwargs as a Python expression string). Env defaults: 2 toy agents, 4 drones; other
# sizes with --env-kwargs n_drones:8 (and --eval-env-kwargs n_drones:8 for -optimize, which rl_zoo3 2.9
# does not fill from the YAML's env_kwargs).
# Status: starting points, not yet tuned to the targets of the tooling issue (a 4-drone fleet at 90% of
# drones at target); each comment says what is known.

# The toy k-agent env (2 agents by default). Untuned.
sb3_multicritic/MultiAgentGoal-v0:
  n_envs: 4
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 256
  critic: multi

# 4-drone navigation, direction commands. Measured (seed 0, 2M steps, about 50 min on one core; then
# python -m sb3_multicritic.evaluation MODEL --env quad_envs/MultiQuadNav-v0 --episodes 50): 75.5% of drones at
# their targets, 26% of episodes with a collision, 74% successful. The bar (90% / 5%) is not reached yet.
quad_envs/MultiQuadNav-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 512
  gamma: 0.98
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  critic: multi

# Hover with rotor balancing on 4-D motor control. Untuned.
quad_envs/QuadHover-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 512
  gamma: 0.98
  learning_rate: !!float 3e-4
  critic: multi

# The multi-objective arm (three conflicting sub-targets, action groups from the env). Untuned.
quad_envs/Arm-v0:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  gamma: 0.95
  critic: multi
