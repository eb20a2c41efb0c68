"""The rl_zoo3 launcher: registers MultiCriticPPO as ``mcppo`` (algorithm, Optuna sampler and converter)."""

import sys
from pathlib import Path

# The repository's zoo_configs/ (editable installs), then the copy a regular install puts under sys.prefix.
CONFIG_DIRS = (Path(__file__).resolve().parents[2] / "zoo_configs", Path(sys.prefix) / "zoo_configs")


def register() -> None:
    """
    Add ``mcppo`` to rl_zoo3's ``ALGOS``, ``HYPERPARAMS_SAMPLER`` and ``HYPERPARAMS_CONVERTER``, and the entry key
    ``vectorization_mode`` to its experiment manager (:class:`~sb3_multicritic.zoo.manager.ExperimentManager`).

    The sampler is rl_zoo3's PPO one (MultiCriticPPO has all of PPO's hyperparameters); the new arguments
    (``critic``, ``ratio``, ...) come from the YAML entry, which rl_zoo3 merges with the sampled values.
    Importing :mod:`quad_envs` registers the quadcopter env ids in this process.
    """
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt, utils

    import quad_envs  # noqa: F401  (registers quad_envs/...)
    import sb3_multicritic
    from sb3_multicritic.zoo.manager import ExperimentManager

    rl_zoo3.train.ExperimentManager = ExperimentManager
    utils.ALGOS["mcppo"] = sb3_multicritic.MultiCriticPPO
    hyperparams_opt.HYPERPARAMS_SAMPLER["mcppo"] = hyperparams_opt.sample_ppo_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["mcppo"] = hyperparams_opt.convert_onpolicy_params


def default_config(algo: str) -> Path | None:
    """The shipped ``zoo_configs/<algo>.yml``, when it exists."""
    for folder in CONFIG_DIRS:
        path = folder / f"{algo}.yml"
        if path.is_file():
            return path
    return None


from sb3_multicritic.zoo.entry import ZOO_KEYS, validate_config  # noqa: E402  (the one reader of zoo_configs)

__all__ = ["CONFIG_DIRS", "ZOO_KEYS", "default_config", "register", "validate_config"]
