"""The rl_zoo3 side of the launcher: MultiCriticPPO registered as ``mcppo`` (needs the ``[zoo]`` extra)."""

from sb3_multicritic.common.joint_envs import require


def register() -> None:
    """
    Add ``mcppo`` to rl_zoo3's ``ALGOS``, ``HYPERPARAMS_SAMPLER`` and ``HYPERPARAMS_CONVERTER``, and the entry keys
    ``vectorization_mode`` and ``info_keys`` to its experiment manager
    (:class:`~sb3_multicritic.zoo.manager.ExperimentManager`).

    The sampler is rl_zoo3's PPO one (MultiCriticPPO has all of PPO's hyperparameters); the new arguments
    (``critic``, ``ratio``, ...) come from the YAML entry, which rl_zoo3 merges with the sampled values.
    Importing :mod:`quad_envs` registers the quadcopter env ids in this process.

    :raises ImportError: naming the ``[zoo]`` extra when rl_zoo3 is not installed
    """
    require("rl_zoo3", "zoo")
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt, utils

    import quad_envs  # noqa: F401  (registers quad_envs/...)
    from sb3_multicritic.ppo_multicritic import MultiCriticPPO
    from sb3_multicritic.zoo.manager import ExperimentManager

    rl_zoo3.train.ExperimentManager = ExperimentManager
    utils.ALGOS["mcppo"] = MultiCriticPPO
    hyperparams_opt.HYPERPARAMS_SAMPLER["mcppo"] = hyperparams_opt.sample_ppo_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["mcppo"] = hyperparams_opt.convert_onpolicy_params
