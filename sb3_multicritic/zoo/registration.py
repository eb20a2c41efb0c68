"""The rl_zoo3 side of the launcher: MultiCriticPPO registered as ``mcppo`` (needs the ``[zoo]`` extra)."""

from sb3_multicritic.common.joint_envs import require


def register() -> None:
    """
    Add ``mcppo`` to rl_zoo3's ``ALGOS``, ``HYPERPARAMS_SAMPLER`` and ``HYPERPARAMS_CONVERTER``, and the entry keys
    ``vectorization_mode`` and ``info_keys`` to its experiment manager
    (:class:`~sb3_multicritic.zoo.manager.ExperimentManager`).

    The sampler is the project's (:func:`sb3_multicritic.experiments.tuning.sample_params`: the optimization
    hyperparameters and ``normalize_value``; the entry's architecture and ``policy_kwargs`` are kept, which rl_zoo3's
    PPO sampler would replace); the other arguments (``critic``, ``ratio``, ...) come from the YAML entry, which
    rl_zoo3 merges with the sampled values.
    Importing :mod:`quad_envs` registers the quadcopter env ids in this process.

    :raises ImportError: naming the ``[zoo]`` extra when rl_zoo3 is not installed
    """
    require("rl_zoo3", "zoo")
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt, utils

    import quad_envs  # noqa: F401  (registers quad_envs/...)
    from sb3_multicritic.experiments import tuning
    from sb3_multicritic.ppo_multicritic import MultiCriticPPO
    from sb3_multicritic.zoo.manager import ExperimentManager

    rl_zoo3.train.ExperimentManager = ExperimentManager
    utils.ALGOS["mcppo"] = MultiCriticPPO
    hyperparams_opt.HYPERPARAMS_SAMPLER["mcppo"] = tuning.sample_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["mcppo"] = tuning.convert_params
