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

# 4-drone navigation, direction commands. The bar of the tooling issue (90% of drones at target, at most 5% of
# episodes with a collision, within 2M steps) is NOT reached. Measured on the 2-core dev machine, 2M steps per seed
# (45-60 min on one core), then python -m sb3_multicritic.evaluation MODEL --env quad_envs/MultiQuadNav-v0
# --episodes 100 (deterministic, default env): this entry, seed 0: 78.7% of drones at target / 23% of episodes
# with a collision; seed 1: 80.5% / 22%. Variants, seed 0, trained alike with these changes:
#   policy_kwargs "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))" and gamma 0.99: 83.5% / 17%;
#   the same, trained with env_kwargs safety_radius 0.15 (collisions at 0.3 m) and evaluated on the default env:
#   82.5% / 16%; that plus policy_kwargs log_std_init -1 and learning_rate lin_3e-4: 82.0% / 18%;
#   the same net and gamma with proximity_margin 0.3 and proximity_penalty 2.0, or 0.4 / 2.0 with
#   collision_penalty 50: under 5% of drones at target after 300-500k steps (stopped).
# Straight flights at full speed would collide in 22% of these episodes; the seed-1 policy avoids about half of
# those (60 episodes) but passes other drones at 0.16-0.25 m (collision distance 0.2 m). With env_kwargs
# observe_neighbors 3 and this entry's joint actor learning was slower (8% at target after 600k steps, against
# 74-84% without it). With the shared actor instead (policy_kwargs "dict(shared_actor=True, net_arch=dict(pi=[256,
# 256], vf=[256, 256]))", gamma 0.99, env_kwargs observe_neighbors 3: one MLP on each drone's slot, which holds its 3
# nearest neighbours) the fleet reaches the same level in half the steps, 1M steps: seed 0 82.5% / 21%, seed 1
# 77.7% / 25% (seed 0 after 200k steps: 79.5% / 23%), i.e. it learns the targets sooner, not the avoidance; the
# shared actor also trained with proximity_margin 0.3 and proximity_penalty 3.0 (seed 0, 1M steps): 83.8% / 18%,
# closest approach 0.41 m (0.37 m for the others). Both trained on to 1.6M steps: 83.3% / 20% and 82.3% / 19%.
# The shared actor with bound_coef 0.01 (keeps the Gaussian mean near the action bounds: without it 29% of the
# deterministic actions' means lay beyond them, where the clipped exploration noise does nothing), 800k steps,
# seed 0, 50 episodes: 81.0% / 20%; with that and proximity_margin 0.3, proximity_penalty 3.0: 84.5% / 16%; with
# a wider proximity zone, proximity_margin 0.5 and proximity_penalty 2.5 (training starts then 0.8 m apart, the
# default env's 0.5 m), 100 episodes: 82.5% / 19% at 800k (its 400k checkpoint: 93.5% / 6% on the first 50
# episodes, 82% / 18% on all 100: use 100 episodes); the same with learning_rate lin_3e-4 for 1M steps, 100
# episodes: seed 1 85.8% / 15%, seed 2 78.7% / 22%.
# The scripted quad_envs.PotentialFieldPolicy (full speed to the target, pushed away from drones nearer than
# 0.8 m; evaluate(PotentialFieldPolicy(env), env, 100, seed=500000)) reaches 99% / 0% on these episodes: the bar
# is reachable. The learned policies probed fly the same command whether a drone ahead is 0.8 m or 0.3 m away,
# i.e. they learn no reactive avoidance yet. Shared actor, bound_coef 0.01, learning_rate lin_3e-4, seed 0, 100
# episodes: with proximity_horizon 0.6 and proximity_penalty 2.0 (the penalty at the closest approach ahead),
# 600k steps: 83.0% / 17%; that with gSDE (use_sde, sde_sample_freq 16, log_std_init -2, no bound_coef), 400k:
# 84.3% / 20%; with collision_mode remove in training, 400k: 78.5% / 22%; with swap_probability 0.3 (mirrored
# targets, more encounters), 1M: 83.0% / 17%; swap_probability 0.5 and collision_mode remove, 1M: 82.5% / 19%.
# Behaviour cloning PotentialFieldPolicy into the same shared actor (36k expert steps) gives 99.8% / 0%: the
# actor and its observation can express the avoidance, PPO does not find it. Starting from less noise
# (log_std_init -1 or -1.5, with the proximity_horizon above) only slows learning: 400k steps, 31% / 16% and 2% / 13%.
# PPO fine-tuning from that cloned actor (log_std_init -1, the proximity_horizon above, 200k steps) keeps it:
# learning_rate 1e-4: 99.3% / 1%, 3e-4: 94.8% / 2%. The avoiding fleet is stable under PPO; PPO does not reach it.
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
