"""The rl_zoo3 launcher: registers MultiCriticPPO as ``mcppo`` (algorithm, Optuna sampler and converter)."""

import inspect
import sys
from pathlib import Path
from typing import Any

from sb3_multicritic.common.type_aliases import CRITIC_MODES, RATIO_MODES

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


#: Keys rl_zoo3 reads itself from a YAML entry (they are not arguments of the algorithm).
ZOO_KEYS = {
    "n_envs",
    "n_timesteps",
    "policy",
    "env_kwargs",
    "normalize",
    "normalize_kwargs",
    "env_wrapper",
    "frame_stack",
    "callback",
    "vec_env_wrapper",
    "monitor_kwargs",
    "policy_kwargs",
    "learning_rate",
    "clip_range",
    "clip_range_vf",
    "vectorization_mode",  # ours: "vector_entry_point" trains on the id's batched env (see zoo.manager)
}


def validate_config(path: str | Path, algo: str) -> dict[str, dict[str, Any]]:
    """
    Check an rl_zoo3 hyperparameter file before any training: every env id registered, every key an argument of
    the algorithm or one of rl_zoo3's own, every value of the type of the argument's default.

    :param path: the YAML file
    :param algo: ``"mcppo"`` or an rl_zoo3 algorithm name
    :return: the parsed entries
    :raises ValueError: naming the file, the env id, the key and what is expected
    """
    import gymnasium as gym
    import yaml
    from rl_zoo3 import utils

    register()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No hyperparameter file at {path}")
    entries = yaml.safe_load(path.read_text()) or {}
    if not isinstance(entries, dict):
        raise ValueError(f"{path}: expected a mapping from env ids to hyperparameters, got {type(entries).__name__}")
    parameters = inspect.signature(utils.ALGOS[algo].__init__).parameters
    for env_id, entry in entries.items():
        if env_id not in gym.registry and ":" not in env_id:
            raise ValueError(f"{path}: env id {env_id!r} is not registered (known ids include {sorted(gym.registry)[:5]} ...)")
        for key, value in (entry or {}).items():
            if key not in parameters and key not in ZOO_KEYS:
                raise ValueError(
                    f"{path}: {env_id}: unknown key {key!r}; expected an argument of {utils.ALGOS[algo].__name__} "
                    f"or one of rl_zoo3's keys {sorted(ZOO_KEYS)}"
                )
            default = parameters[key].default if key in parameters else None
            expected = _expected_type(default)
            if key not in ZOO_KEYS and expected is not None and not _matches(value, expected):
                raise ValueError(
                    f"{path}: {env_id}: {key}={value!r} has type {type(value).__name__}, expected {expected.__name__}"
                )
        _check_callbacks(path, env_id, (entry or {}).get("callback"))
        for key, allowed in (("critic", CRITIC_MODES), ("ratio", RATIO_MODES)):
            if key in (entry or {}) and key in parameters and entry[key] not in allowed:
                raise ValueError(f"{path}: {env_id}: {key}={entry[key]!r}, expected one of {allowed}")
    return entries


def _check_callbacks(path: Path, env_id: str, callbacks: Any) -> None:
    """Every ``callback`` of an entry an importable class, called with arguments it takes (as rl_zoo3 will)."""
    import importlib

    if callbacks is None:
        return
    for callback in callbacks if isinstance(callbacks, list) else [callbacks]:
        name, kwargs = next(iter(callback.items())) if isinstance(callback, dict) and len(callback) == 1 else (callback, {})
        module, _, attribute = str(name).rpartition(".")
        try:
            cls = getattr(importlib.import_module(module), attribute)
        except (ImportError, AttributeError, ValueError):
            raise ValueError(
                f"{path}: {env_id}: callback {name!r} is not an importable class path "
                f"(expected e.g. sb3_multicritic.common.callbacks.BehaviorCloningCallback)"
            ) from None
        parameters = inspect.signature(cls.__init__).parameters
        for key in kwargs or {}:
            if key not in parameters:
                raise ValueError(
                    f"{path}: {env_id}: callback {name}: unknown argument {key!r}; expected one of "
                    f"{sorted(parameters.keys() - {'self', 'args', 'kwargs'})}"
                )


def _expected_type(default: Any) -> type | None:
    if default is None or default is inspect.Parameter.empty:
        return None
    return bool if isinstance(default, bool) else float if isinstance(default, float) else type(default)


def _matches(value: Any, expected: type) -> bool:
    if expected is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if expected is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, expected)
