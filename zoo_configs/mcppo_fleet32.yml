# A fleet of 32 drones learned from scratch (no expert, no cloning) with the parameter-shared actor and critic: the
# from-scratch recipe (zoo_configs/mcppo_from_scratch.yml) with critic: shared at n_drones 32. Neither network grows
# with the fleet, so a model of another fleet size continues here (-i, through resize_fleet), which makes a
# fleet-size curriculum one command per stage. fast_tanh and slot_chunk_rows change how the networks compute, not
# what they hold (together 1.7x the update's speed at 32 drones, with one torch thread: docs/performance.md), so a
# model continued with -i takes them from here:
#
#   stage 1, 7 drones from scratch (the shared-critic grid's n = 7 shared cell is this stage):
#     python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0 \
#         --conf-file zoo_configs/mcppo_from_scratch.yml --env-kwargs n_drones:7 -params critic:"'shared'" --seed 0
#   stage 2, 32 drones from the stage-1 model:
#     python -m sb3_multicritic.zoo train --algo mcppo --env quad_envs/MultiQuadNav-v0 \
#         --conf-file zoo_configs/mcppo_fleet32.yml -i STAGE1.zip --seed 0 --save-freq 250000 --eval-freq -1 \
#         --num-threads 1
#   or 32 drones from scratch: the same command without -i.
#
# The arena grows with the fleet as the env's default does, half-width 1 + 0.25 sqrt(n) m (2.41 m at 32 drones, 1.66 m
# at 7): 0.73 m^2 of floor per drone at 32 against 1.6 m^2 at 7, a denser fleet. Each drone observes its 3 nearest
# neighbours, as at every other fleet size (the slot the shared networks read). Evaluate on the Bullet env:
#   python -m sb3_multicritic.evaluation MODEL.zip --env quad_envs/MultiQuadNav-v0 \
#       --env-kwargs n_drones:32 observe_neighbors:3 --episodes 100
quad_envs/MultiQuadNav-v0:
  n_envs: 64
  n_timesteps: !!float 3e6
  vectorization_mode: vector_entry_point
  info_keys: [is_success]
  policy: 'MlpPolicy'
  policy_kwargs: "dict(shared_actor=True, net_arch=dict(pi=[128, 128], vf=[128, 128]), fast_tanh=True, slot_chunk_rows=1024)"
  env_kwargs:
    n_drones: 32
    observe_neighbors: 3
    proximity_horizon: 0.6
    proximity_penalty: 2.0
    collision_mode: remove
    swap_probability: 0.8
    collision_margin: 0.06
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  bound_coef: 0.1
  critic: shared
