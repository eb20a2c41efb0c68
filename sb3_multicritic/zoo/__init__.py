"""The rl_zoo3 launcher (:mod:`.registration`, :mod:`.manager`, ``python -m sb3_multicritic.zoo``) and the one reader
of zoo_configs entries (:mod:`.entry`), which needs no rl_zoo3: the grid and ``python -m sb3_multicritic`` read the
same files on a plain install."""

from sb3_multicritic.zoo.entry import CONFIG_DIRS, ZOO_KEYS, default_config, validate_config
from sb3_multicritic.zoo.registration import register

__all__ = ["CONFIG_DIRS", "ZOO_KEYS", "default_config", "register", "validate_config"]
