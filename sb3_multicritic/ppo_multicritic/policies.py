"""Policy aliases of :class:`~sb3_multicritic.MultiCriticPPO`."""

from sb3_multicritic.common.policies import (
    MultiCriticCnnPolicy,
    MultiCriticMultiInputPolicy,
    MultiCriticPolicy,
)

MlpPolicy = MultiCriticPolicy
CnnPolicy = MultiCriticCnnPolicy
MultiInputPolicy = MultiCriticMultiInputPolicy
