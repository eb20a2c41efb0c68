"""Multi-critic policy optimization for Stable-Baselines3."""

import gymnasium as gym

from sb3_multicritic.common.buffers import (
    MultiCriticDictRolloutBuffer,
    MultiCriticRolloutBuffer,
)
from sb3_multicritic.common.envs import MultiAgentGoalEnv
from sb3_multicritic.common.joint_envs import (
    MultiTaskEnv,
    PettingZooJointEnv,
    make_mo_env,
    make_pettingzoo_env,
)
from sb3_multicritic.common.metrics import similarity
from sb3_multicritic.common.policies import (
    MultiCriticCnnPolicy,
    MultiCriticMultiInputPolicy,
    MultiCriticPolicy,
)
from sb3_multicritic.common.wrappers import VectorRewardWrapper
from sb3_multicritic.ppo_multicritic import MultiCriticPPO, resize_fleet
from sb3_multicritic.version import __version__ as __version__

if "sb3_multicritic/MultiAgentGoal-v0" not in gym.registry:
    gym.register("sb3_multicritic/MultiAgentGoal-v0", entry_point="sb3_multicritic.common.envs:MultiAgentGoalEnv")

__all__ = [
    "MultiAgentGoalEnv",
    "MultiCriticCnnPolicy",
    "MultiCriticDictRolloutBuffer",
    "MultiCriticMultiInputPolicy",
    "MultiCriticPPO",
    "MultiCriticPolicy",
    "MultiCriticRolloutBuffer",
    "MultiTaskEnv",
    "PettingZooJointEnv",
    "VectorRewardWrapper",
    "make_mo_env",
    "make_pettingzoo_env",
    "resize_fleet",
    "similarity",
]
