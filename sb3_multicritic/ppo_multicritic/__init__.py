from sb3_multicritic.ppo_multicritic.fleet_size import resize_fleet
from sb3_multicritic.ppo_multicritic.policies import (
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
)
from sb3_multicritic.ppo_multicritic.ppo_multicritic import MultiCriticPPO

__all__ = ["CnnPolicy", "MlpPolicy", "MultiCriticPPO", "MultiInputPolicy", "resize_fleet"]
