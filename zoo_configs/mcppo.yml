# MultiCriticPPO hyperparameters in rl_zoo3's format, one entry per env id.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0
# The keys are MultiCriticPPO's arguments (critic, ratio, ...) plus rl_zoo3's own (n_envs, n_timesteps,
# normalize, policy_kwargs as a Python expression string). Env defaults: 2 toy agents, 4 drones; other
# sizes with --env-kwargs n_drones:8 (and --eval-env-kwargs n_drones:8 for -optimize, which rl_zoo3 2.9
# does not fill from the YAML's env_kwargs).
# Status: each comment says what the entry reaches, measured. vectorization_mode: vector_entry_point (ours, read by
# the launcher, the grid and python -m sb3_multicritic) trains on the id's batched env instead of a DummyVecEnv;
# info_keys (ours) names the info keys its per-env dicts get (default all; each key costs microseconds per env).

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
# env): a warm start that clones quad_envs.PotentialFieldPolicy (the scripted fleet, MultiQuadNavEnv.scripted_action)
# into the shared actor from 40k expert steps, sets the exploration std to exp(-1) and trains the critics alone for
# 40960 steps; then PPO on the env's rewards, with the penalty at the closest approach ahead (proximity_horizon) and
# the bound loss. Measured (seeds 0-2, 4.5 min each on one core; python -m sb3_multicritic.evaluation MODEL --env
# quad_envs/MultiQuadNav-v0 --env-kwargs n_drones:4 observe_neighbors:3 --episodes 100, deterministic): 99.0% / 1%,
# 98.5% / 2%, 98.3% / 2% of drones at target / episodes with a collision (docs/results/batched_navigation.json; the
# scripted fleet 99% / 0%, straight flights at full speed 87% / 19%). Runs from scratch (no warm start):
# docs/results/from_scratch_runs.json. The entry's earlier measurements are in CHANGELOG.md.
quad_envs/MultiQuadNav-v0:
  n_envs: 8
  n_timesteps: !!float 2e5
  vectorization_mode: vector_entry_point
  info_keys: [is_success]  # the per-env info dicts: SB3 reads is_success; the trainer and the rates read the arrays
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
