"""PyBullet quadcopter environments of multi-critic policy optimization; importing registers the ids."""

import gymnasium as gym

from quad_envs.arm import ArmEnv
from quad_envs.fleet_env import ACTION_MODELS, COLLISION_MODES, QuadFleetEnv
from quad_envs.hover import QuadHoverEnv
from quad_envs.model import QuadrotorModel
from quad_envs.navigation import MultiQuadNavEnv
from quad_envs.scripted import PotentialFieldPolicy
from quad_envs.wind import WIND_MODES

ENV_IDS = {
    "quad_envs/QuadHover-v0": "quad_envs.hover:QuadHoverEnv",
    "quad_envs/MultiQuadNav-v0": "quad_envs.navigation:MultiQuadNavEnv",
    "quad_envs/Arm-v0": "quad_envs.arm:ArmEnv",
}
#: The batched envs, ``gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", **kwargs)``.
VECTOR_ENTRY_POINTS = {
    "quad_envs/QuadHover-v0": "quad_envs.vector_env:QuadHoverVectorEnv",
    "quad_envs/MultiQuadNav-v0": "quad_envs.vector_env:MultiQuadNavVectorEnv",
}
for _env_id, _entry_point in ENV_IDS.items():
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=_entry_point, vector_entry_point=VECTOR_ENTRY_POINTS.get(_env_id))

__all__ = [
    "ACTION_MODELS",
    "ArmEnv",
    "COLLISION_MODES",
    "ENV_IDS",
    "WIND_MODES",
    "MultiQuadNavEnv",
    "PotentialFieldPolicy",
    "QuadFleetEnv",
    "QuadHoverEnv",
    "QuadrotorModel",
    "VECTOR_ENTRY_POINTS",
]
