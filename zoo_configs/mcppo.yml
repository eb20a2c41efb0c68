# MultiCriticPPO hyperparameters in rl_zoo3's format, one entry per env id.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0
# The keys are MultiCriticPPO's arguments (critic, ratio, ...) plus rl_zoo3's own (n_envs, n_timesteps,
# normalize, policy_kwargs as a Python expression string). Env defaults: 2 toy agents, 4 drones; other
# sizes with --env-kwargs n_drones:8 (and --eval-env-kwargs n_drones:8 for -optimize, which rl_zoo3 2.9
# does not fill from the YAML's env_kwargs).
# Status: each comment says what the entry reaches, measured; the navigation entry does not reach the bar of
# the tooling issue yet (90% of 4 drones at target, at most 5% of episodes with a collision).

# The toy k-agent env (2 agents by default). Measured (seed 0, 50k steps, 1.5 min; 50 deterministic episodes):
# per-agent returns -4.6 / -4.4 against -32 / -34 for random actions.
sb3_multicritic/MultiAgentGoal-v0:
  n_envs: 4
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 256
  critic: multi

# 4-drone navigation, direction commands. Measured on the 2-core dev machine, 2M steps per seed (about 55 min
# on one core; python -m sb3_multicritic.experiments run --root R --n-drones 4 --critics multi --seeds 2
# --timesteps 2000000), then python -m sb3_multicritic.evaluation MODEL --env quad_envs/MultiQuadNav-v0 --episodes 50
# (deterministic): seed 0: 79.0% of drones at their targets, 22% of episodes with a collision, 78% successful;
# seed 1: 84.5% / 18% / 82%. The bar of the tooling issue (90% / 5%) is NOT reached: the policy reaches its
# targets but still collides, mostly in mid-flight. (Before the proximity term, seed 0: 75.5% / 26% / 74%.)
# With env_kwargs observe_neighbors: 3 learning was slower (training statistics: 8% at target after 600k steps,
# against 74-84% without it).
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

# Hover with rotor balancing on 4-D motor control, 1 drone. Measured (seed 0, 1M steps with the zoo launcher; then
# 50 deterministic episodes with the evaluation command): return 237.9 of at most 240, every episode the full 8 s,
# the drone within 0.15 m of its hover point at the end in all 50 (zero rotor commands: -62 and a fall after 2.7 s).
quad_envs/QuadHover-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 512
  gamma: 0.98
  learning_rate: !!float 3e-4
  critic: multi

# The multi-objective arm (three conflicting sub-targets, action groups from the env). Measured (seed 0, 500k
# steps with the zoo launcher; 50 deterministic episodes): per-objective returns -12.4 / -36.6 / -50.3 (sum -99),
# no better than holding the arm still (-30.6 / -31.2 / -31.3, sum -93; random actions -220): NOT tuned yet.
quad_envs/Arm-v0:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  gamma: 0.95
  critic: multi
