# MultiCriticPPO hyperparameters in rl_zoo3's format, one entry per env id.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0
# The keys are MultiCriticPPO's arguments (critic, ratio, ...) plus rl_zoo3's own (n_envs, n_timesteps,
# normalize, policy_kwargs as a Python expression string). Env defaults: 2 toy agents, 4 drones; other
# sizes with --env-kwargs n_drones:8 (and --eval-env-kwargs n_drones:8 for -optimize, which rl_zoo3 2.9
# does not fill from the YAML's env_kwargs).
# Status: each comment says what the entry reaches, measured. vectorization_mode: vector_entry_point (ours, read by
# the launcher, the grid and python -m sb3_multicritic) trains on the id's batched env instead of a DummyVecEnv.

# The toy k-agent env (2 agents by default). Measured (seed 0, 50k steps, 1.5 min; 50 deterministic episodes):
# per-agent returns -4.6 / -4.4 against -32 / -34 for random actions.
sb3_multicritic/MultiAgentGoal-v0:
  n_envs: 4
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 256
  critic: multi

# 4-drone navigation, direction commands, trained on the batched env (vectorization_mode; evaluated on the Bullet
# env): a warm start from the scripted fleet, then PPO. The callback clones
# quad_envs.PotentialFieldPolicy (MultiQuadNavEnv.scripted_action) into the shared actor from 40k expert steps,
# sets the exploration std to exp(-1) and trains the critics alone for the first 40960 steps; then PPO trains
# actor and critics on the env's rewards, with the penalty at the closest approach ahead (proximity_horizon) and the
# bound loss. Reaches the bar of the tooling issue (90% of drones at target, at most 5% of episodes with a
# collision, within 2M env steps) in 240k env steps (40k the expert's), about 11 min per seed (two at a time on the
# 2-core dev machine). Measured with the zoo launcher (seeds 0-3), then python -m sb3_multicritic.evaluation MODEL
# --env quad_envs/MultiQuadNav-v0 --env-kwargs n_drones:4 observe_neighbors:3 --episodes 100 (deterministic,
# seeds from 500000): 99.0% of drones at target / 1% of episodes with a collision, 97.5% / 3%, 98.3% / 2%, 98.3% / 2%
# (aggregated reward 817, 807, 800, 787). On the batched env (vectorization_mode: vector_entry_point, seeds 0-2,
# 4.5 min per seed at 870-1010 training steps/s, the update being the bottleneck), evaluated on the Bullet env:
# 99.0% / 1%, 98.5% / 2%, 98.3% / 2% (docs/results/batched_navigation.json).
# Without the critics' warm-up (value_warmup_steps 0) PPO's first updates, on untrained critics, cost seed 0 most of
# the clone's avoidance: 94.3% / 6% (seed 1: 98.0% / 2%); the clone alone (seed 0, no PPO): 100% / 0%.
# The scripted fleet: 99% / 0% on these episodes; straight flights at full speed: 87% / 19%.
# From scratch (no callback, log_std 0, learning_rate lin_3e-4 and the rest as here, or a joint actor, other
# penalties, gSDE, collision_mode remove, mirrored targets) every variant tried plateaued at 78-86% of drones at
# target and 15-25% of episodes with a collision within 2M steps: PPO alone does not find the avoidance, though
# the actor can hold it.
quad_envs/MultiQuadNav-v0:
  n_envs: 8
  n_timesteps: !!float 2e5
  vectorization_mode: vector_entry_point
  policy: 'MlpPolicy'
  policy_kwargs: "dict(shared_actor=True, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  env_kwargs:
    observe_neighbors: 3
    proximity_horizon: 0.6
    proximity_penalty: 2.0
  callback:
    - sb3_multicritic.common.callbacks.BehaviorCloningCallback:
        expert_steps: 40000
        log_std: -1.0
        value_warmup_steps: 40960
  n_steps: 512
  batch_size: 512
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 1e-4
  bound_coef: 0.01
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
# steps with the zoo launcher, 18 min on one core; then 50 deterministic episodes with the evaluation command):
# per-objective returns -19.7 / -26.4 / -21.7 (sum -68), better than holding the arm still on every objective
# (-30.6 / -31.2 / -31.3, sum -93; random actions -220), i.e. it follows its targets only partly. ratio joint:
# the elbow joints move the wrist and the hand too, so their ratio must see all three advantages; with the
# default per_dim ratio the same budget gave -12.4 / -36.6 / -50.3 (sum -99).
quad_envs/Arm-v0:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  gamma: 0.95
  critic: multi
  ratio: joint
