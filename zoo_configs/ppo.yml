# SB3 PPO (the single-critic baseline) on the same envs, in rl_zoo3's format.
# Train:    python -m sb3_multicritic.zoo train --algo ppo --env quad_envs/MultiQuadNav-v0
# The keys are PPO's arguments plus rl_zoo3's own (n_envs, n_timesteps, normalize, ...).
# Status: each comment says what is known (measured or untuned).

# The toy k-agent env. Measured (seed 0, 50k steps; 50 deterministic episodes): per-agent returns -4.2 / -4.7
# against -32 / -34 for random actions.
sb3_multicritic/MultiAgentGoal-v0:
  n_envs: 4
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 256

# 4-drone navigation, direction commands, from scratch. Measured (seed 0, 2M steps with the zoo launcher, 56 min
# sharing the 2 cores; then python -m sb3_multicritic.evaluation MODEL --env quad_envs/MultiQuadNav-v0 --episodes
# 100): 84.8% of drones at target, 16% of episodes with a collision (1M steps: 76.2% / 21%), like the mcppo
# variants from scratch; short of the bar the mcppo entry reaches with its warm start, which does not carry over
# to SB3's joint actor: cloning the scripted fleet into PPO's MlpPolicy (net_arch pi/vf [256, 256], env_kwargs
# observe_neighbors 3, BehaviorCloningCallback expert_steps 40000, seed 0) gives 38% of drones at target and 15% of
# episodes with a collision on the 100 evaluation episodes (the shared actor's clone: 100% / 0%).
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

# Hover with rotor balancing on 4-D motor control, 1 drone. Measured (seed 0, 1M steps with the zoo launcher, 35 min
# sharing the 2 cores with two other trainings; then 50 deterministic episodes with the evaluation command): return
# 237.4 of at most 240, every episode the full 8 s and the drone within 0.15 m of its hover point at the end in all
# 50 (the mcppo entry: 237.9).
quad_envs/QuadHover-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 512
  gamma: 0.98
  learning_rate: !!float 3e-4

# The multi-objective arm (three conflicting sub-targets). Measured (seed 0, 500k steps with the zoo launcher, 9 min
# sharing the 2 cores; then 50 deterministic episodes with the evaluation command): per-objective returns
# -21.4 / -24.5 / -20.2 (sum -66), better than holding the arm still on every objective (-30.6 / -31.2 / -31.3);
# the mcppo entry (multi critic, joint ratio): -19.7 / -26.4 / -21.7 (sum -68).
quad_envs/Arm-v0:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  gamma: 0.95
