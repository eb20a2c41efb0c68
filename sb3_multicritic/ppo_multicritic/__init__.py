from sb3_multicritic.ppo_multicritic.policies import (
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
)
from sb3_multicritic.ppo_multicritic.ppo_multicritic import MultiCriticPPO

__all__ = ["CnnPolicy", "MlpPolicy", "MultiCriticPPO", "MultiInputPolicy"]
