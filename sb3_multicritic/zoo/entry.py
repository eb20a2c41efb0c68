"""
One reader of zoo_configs entries for the grid and ``python -m sb3_multicritic``, preprocessing them as rl_zoo3's
launcher does (with rl_zoo3's own helpers: callbacks, wrapper classes, policy classes).

An entry is read in two steps. :func:`zoo_hyperparams` checks the file (:func:`sb3_multicritic.zoo.validate_config`)
and gives the entry's keys that picklable run specs can carry (Python expressions evaluated, schedules built; the
class paths of ``callback`` and ``env_wrapper`` left as written). :func:`training_setup`, in the process that trains,
splits those into the algorithm's arguments and a :class:`TrainingSetup` that builds the training VecEnv as rl_zoo3
does: ``make_vec_env`` with ``env_wrapper`` and ``monitor_kwargs``, then ``VecNormalize`` (``normalize``, with the
algorithm's ``gamma``). ``frame_stack`` and ``vec_env_wrapper`` need a VecEnv at evaluation too, which the grid's
episode-by-episode evaluation on the Bullet env does not have: they are refused with an error naming the launcher.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

#: rl_zoo3 keys of an entry that are not arguments of the algorithm (the training setup's).
SETUP_KEYS = ("n_envs", "vectorization_mode", "normalize", "callback", "env_wrapper", "monitor_kwargs")
#: rl_zoo3 keys that the grid and the main command do not apply (the zoo launcher does): refused, not dropped.
LAUNCHER_ONLY_KEYS = ("frame_stack", "vec_env_wrapper", "normalize_kwargs")
#: Keys of the entry that are neither the algorithm's nor the setup's: read elsewhere (``env_kwargs``), or set by
#: the caller (``n_timesteps``: the budget; ``policy``: MlpPolicy; ``critic``: the grid's cell).
_NOT_ARGUMENTS = ("n_timesteps", "policy", "env_kwargs", "critic")
#: Entry values given as Python expressions, in rl_zoo3's format.
_EXPRESSIONS = ("policy_kwargs", "normalize", "monitor_kwargs")


def shipped_config(config: str | Path | None) -> str | Path | None:
    """``config`` itself, or the shipped ``zoo_configs/<config>.yml`` when ``config`` is such a name and no file."""
    from sb3_multicritic.zoo import default_config

    if isinstance(config, str) and not Path(config).is_file() and "/" not in config and not config.endswith(".yml"):
        return default_config(config) or config
    return config


def read_entry(env_id: str, config: str | Path | None = None) -> tuple[Path | None, dict[str, Any]]:
    """
    The hyperparameter file (``config``, default the shipped ``zoo_configs/mcppo.yml``; None if missing) and the env's
    entry in it (empty if none), the file checked as the zoo launcher checks it (:func:`sb3_multicritic.zoo.validate_config`).

    :raises FileNotFoundError: when ``config`` is given and is no file
    """
    from sb3_multicritic.zoo import default_config, validate_config

    config = shipped_config(config)
    if config is not None and not Path(config).is_file():
        raise FileNotFoundError(f"No hyperparameter file at {config}")
    path = Path(config) if config is not None else default_config("mcppo")
    return path, validate_config(path, "mcppo").get(env_id) or {} if path else {}


def _expression(value: str) -> Any:
    """A Python expression of an entry (``dict(...)``, ``nn.ReLU``), evaluated with no builtins but ``dict``."""
    import torch as th

    return eval(value, {"__builtins__": {}}, {"dict": dict, "nn": th.nn})


def zoo_hyperparams(env_id: str, config: str | Path | None = None) -> dict[str, Any]:
    """
    The algorithm's arguments and the setup's keys (:data:`SETUP_KEYS`) of the env's entry in ``config`` (default:
    the shipped ``zoo_configs/mcppo.yml``; empty if none). As in rl_zoo3, a ``policy_kwargs``, ``normalize`` or
    ``monitor_kwargs`` string is evaluated as a Python expression and ``"lin_<value>"`` for ``learning_rate``,
    ``clip_range`` or ``clip_range_vf`` decays linearly from value to 0.

    :raises ValueError: naming the file, the env and the key, for a key only the launcher applies or a bad schedule
    """
    from stable_baselines3.common.utils import LinearSchedule

    path, entry = read_entry(env_id, config)
    refused = sorted(set(entry) & set(LAUNCHER_ONLY_KEYS))
    if refused:
        raise ValueError(
            f"{path}: {env_id}: {', '.join(refused)} is applied by the zoo launcher (python -m sb3_multicritic.zoo) only, "
            "not by the grid or python -m sb3_multicritic (their evaluation steps single envs): remove it from the "
            "entry or train with the launcher"
        )
    hyperparams = {key: value for key, value in entry.items() if key not in _NOT_ARGUMENTS}
    for key in _EXPRESSIONS:
        if isinstance(hyperparams.get(key), str):
            hyperparams[key] = _expression(hyperparams[key])
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        value = hyperparams.get(key)
        if isinstance(value, str):
            if not value.startswith("lin_"):
                raise ValueError(f"{path}: {env_id}: {key}={value!r}; expected a number or 'lin_<number>'")
            hyperparams[key] = LinearSchedule(float(value[len("lin_") :]), 0.0, 1.0)
    return hyperparams


def zoo_env_kwargs(env_id: str, config: str | Path | None = None) -> dict[str, Any]:
    """The ``env_kwargs`` of the env's entry in ``config`` (default: the shipped ``zoo_configs/mcppo.yml``)."""
    return dict(read_entry(env_id, config)[1].get("env_kwargs") or {})


def pop_callbacks(hyperparams: dict[str, Any]) -> list["BaseCallback"]:
    """
    Remove the ``callback`` key of an entry from ``hyperparams`` and build its callbacks as rl_zoo3 does (a class
    path, or a list of class paths or ``{class path: keyword arguments}``).
    """
    from rl_zoo3.utils import get_callback_list

    return get_callback_list({"callback": hyperparams.pop("callback", None)})


@dataclass
class TrainingSetup:
    """How an entry's training env is built (the rl_zoo3 keys that are not the algorithm's arguments)."""

    n_envs: int = 4
    vectorization_mode: str = "sync"
    #: VecNormalize's arguments, None for no VecNormalize
    normalize: dict[str, Any] | None = None
    #: the gym wrapper of every env (rl_zoo3's ``get_wrapper_class``), None for none
    env_wrapper: Any = None
    monitor_kwargs: dict[str, Any] = field(default_factory=dict)
    callbacks: list["BaseCallback"] = field(default_factory=list)

    def make_vec_env(self, env_id: str, seed: int | None, env_kwargs: dict[str, Any], n_envs: int | None = None) -> "VecEnv":
        """The training VecEnv, as rl_zoo3's ``create_envs`` builds it: the envs (wrapped), then VecNormalize."""
        from stable_baselines3.common.vec_env import VecNormalize

        from sb3_multicritic.common.vec_env import make_vec_env_from_id

        env = make_vec_env_from_id(
            env_id,
            n_envs or self.n_envs,
            seed,
            env_kwargs,
            self.vectorization_mode,
            wrapper_class=self.env_wrapper,
            monitor_kwargs=self.monitor_kwargs or None,
        )
        return env if self.normalize is None else VecNormalize(env, **self.normalize)

    def wrap(self, env: "gym.Env") -> "gym.Env":
        """An evaluation env wrapped as the training envs are (``env_wrapper``)."""
        return env if self.env_wrapper is None else self.env_wrapper(env)


def training_setup(hyperparams: dict[str, Any]) -> tuple[dict[str, Any], TrainingSetup]:
    """
    Split the output of :func:`zoo_hyperparams` into the algorithm's arguments and the :class:`TrainingSetup`
    (callbacks and wrappers built here, in the process that trains: run specs carry their class paths).
    """
    from rl_zoo3.utils import get_wrapper_class

    model_kwargs = {key: value for key, value in hyperparams.items() if key not in SETUP_KEYS}
    normalize = hyperparams.get("normalize", False)
    if normalize:  # rl_zoo3: true, or VecNormalize's arguments; the discount is the algorithm's
        normalize = dict(normalize) if isinstance(normalize, dict) else {}
        if "gamma" in model_kwargs:
            normalize["gamma"] = model_kwargs["gamma"]
    setup = TrainingSetup(
        n_envs=int(hyperparams.get("n_envs", 4)),
        vectorization_mode=hyperparams.get("vectorization_mode", "sync"),
        normalize=normalize or None,
        env_wrapper=get_wrapper_class({"env_wrapper": hyperparams.get("env_wrapper")}),
        monitor_kwargs=dict(hyperparams.get("monitor_kwargs") or {}),
        callbacks=pop_callbacks({"callback": hyperparams.get("callback")}),
    )
    return model_kwargs, setup
