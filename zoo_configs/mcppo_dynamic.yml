# The from-scratch recipe (zoo_configs/mcppo_from_scratch.yml, unchanged and untuned, the same for every critic) on a
# fleet that changes during the episode: the paper's second claim, that a hybrid critic's shared trunk impairs the
# drones whose heads sit idle while separate critics do not.
# Train:    python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0 --conf-file zoo_configs/mcppo_dynamic.yml
# Grid:     python -m sb3_multicritic.experiments run --profile dynamic --root docs/results/dynamic/runs
#
# The first two drones fly from the start, always; each other drone joins within the first 4 s of the 8 s episode,
# leaves the arena once it has held its target for 2 s (counted at target), and goes out of service on a schedule
# that every env of the vector env shares (4-24 s out after 8-24 s in, on the envs' clock across episodes), so that a
# drone's slot, and its critic, can be unused for whole rollouts (a rollout is 128 steps, 4.3 s); one that comes back
# mid-episode has a new start and target. freeze_absent_critics: an optimizer step leaves the value parameters of a
# drone absent from its whole minibatch untouched (a multi critic's member, a hybrid head's row), as the paper's
# multi-critic does; the trainer logs train/join_explained_variance_<i> (how well head i predicts the return where
# its drone appears) and train/absent_value_drift (how far an update moved the values of the drones absent from the
# whole rollout).
quad_envs/MultiQuadNav-v0:
  n_envs: 64
  n_timesteps: !!float 6e6
  vectorization_mode: vector_entry_point
  info_keys: [is_success]
  policy: 'MlpPolicy'
  policy_kwargs: "dict(shared_actor=True, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_kwargs:
    observe_neighbors: 3
    proximity_horizon: 0.6
    proximity_penalty: 2.0
    collision_mode: remove
    swap_probability: 0.8
    collision_margin: 0.06
    fixed_drones: 2
    join_window: [0.0, 4.0]
    hold_seconds: 2.0
    absence_seconds: [4.0, 24.0]
    service_seconds: [8.0, 24.0]
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  bound_coef: 0.1
  freeze_absent_critics: true
  critic: multi
