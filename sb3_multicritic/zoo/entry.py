"""
The one reader of zoo_configs files: :func:`validate_config` checks a file for the zoo launcher (which then
preprocesses it with rl_zoo3's own ``ExperimentManager``, :mod:`sb3_multicritic.zoo.manager`), the grid and
``python -m sb3_multicritic``; for the last two this module also preprocesses an entry as rl_zoo3 does (with its own
helpers for callbacks and wrapper classes).

An entry is read in two steps. :func:`zoo_hyperparams` checks the file (:func:`validate_config`)
and gives the entry's keys that picklable run specs can carry (Python expressions evaluated, schedules built; the
class paths of ``callback`` and ``env_wrapper`` left as written). :func:`training_setup`, in the process that trains,
splits those into the algorithm's arguments and a :class:`TrainingSetup` that builds the training VecEnv as rl_zoo3
does: ``make_vec_env`` with ``env_wrapper`` and ``monitor_kwargs``, then ``VecNormalize`` (``normalize``, with the
algorithm's ``gamma``). ``frame_stack`` and ``vec_env_wrapper`` need a VecEnv at evaluation too, which the grid's
episode-by-episode evaluation on the Bullet env does not have: they are refused with an error naming the launcher.
"""

import importlib
import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_multicritic.common.type_aliases import CRITIC_MODES, RATIO_MODES

if TYPE_CHECKING:
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

#: rl_zoo3 keys of an entry that are not arguments of the algorithm (the training setup's).
SETUP_KEYS = ("n_envs", "vectorization_mode", "info_keys", "normalize", "callback", "env_wrapper", "monitor_kwargs")
#: rl_zoo3 keys that the grid and the main command do not apply (the zoo launcher does): refused, not dropped.
LAUNCHER_ONLY_KEYS = ("frame_stack", "vec_env_wrapper", "normalize_kwargs")
#: Keys of the entry that are neither the algorithm's nor the setup's: read elsewhere (``env_kwargs``), or set by
#: the caller (``n_timesteps``: the budget; ``policy``: MlpPolicy; ``critic``: the grid's cell).
_NOT_ARGUMENTS = ("n_timesteps", "policy", "env_kwargs", "critic")
#: Entry values given as Python expressions, in rl_zoo3's format.
_EXPRESSIONS = ("policy_kwargs", "normalize", "monitor_kwargs")
#: The repository's zoo_configs/ (editable installs), then the copy a regular install puts under sys.prefix.
CONFIG_DIRS = (Path(__file__).resolve().parents[2] / "zoo_configs", Path(sys.prefix) / "zoo_configs")


def default_config(algo: str) -> Path | None:
    """The shipped ``zoo_configs/<algo>.yml``, when it exists."""
    for folder in CONFIG_DIRS:
        path = folder / f"{algo}.yml"
        if path.is_file():
            return path
    return None


def shipped_config(config: str | Path | None) -> str | Path | None:
    """``config`` itself, or the shipped ``zoo_configs/<config>.yml`` when ``config`` is such a name and no file."""
    if isinstance(config, str) and not Path(config).is_file() and "/" not in config and not config.endswith(".yml"):
        return default_config(config) or config
    return config


def read_entry(
    env_id: str, config: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> tuple[Path | None, dict[str, Any]]:
    """
    The hyperparameter file (``config``, default the shipped ``zoo_configs/mcppo.yml``; None if missing) and the env's
    entry in it (empty if none), the file checked as the zoo launcher checks it (:func:`sb3_multicritic.zoo.validate_config`).

    :param overrides: keys that replace the entry's (rl_zoo3's ``--hyperparams``), checked as the file's are; an
        ``env_kwargs`` override is merged into the entry's (its keys win)
    :raises FileNotFoundError: when ``config`` is given and is no file
    """
    named, config = config, shipped_config(config)
    if config is not None and not Path(config).is_file():
        hint = ""
        if isinstance(named, str) and str(named).startswith("fair_"):
            hint = f" (the tuned entries are written by python -m sb3_multicritic.experiments tune-pick --critic {named[5:]})"
        elif isinstance(named, str) and "/" not in named and not named.endswith(".yml"):
            hint = " (neither a file nor the name of one in zoo_configs/)"
        raise FileNotFoundError(f"No hyperparameter file at {config}{hint}")
    path = Path(config) if config is not None else default_config("mcppo")
    entry = validate_config(path, "mcppo").get(env_id) or {} if path else {}
    if overrides:
        env_kwargs = {**(entry.get("env_kwargs") or {}), **(overrides.get("env_kwargs") or {})}
        entry = {**entry, **overrides, **({"env_kwargs": env_kwargs} if env_kwargs else {})}
        validate_entry(f"{path or 'no hyperparameter file'} with the overrides {sorted(overrides)}", env_id, entry, "mcppo")
    return path, entry


def _expression(value: str) -> Any:
    """A Python expression of an entry (``dict(...)``, ``nn.ReLU``), evaluated with no builtins but ``dict``."""
    import torch as th

    return eval(value, {"__builtins__": {}}, {"dict": dict, "nn": th.nn})


def zoo_hyperparams(env_id: str, config: str | Path | None = None, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    The algorithm's arguments and the setup's keys (:data:`SETUP_KEYS`) of the env's entry in ``config`` (default:
    the shipped ``zoo_configs/mcppo.yml``; empty if none). As in rl_zoo3, a ``policy_kwargs``, ``normalize`` or
    ``monitor_kwargs`` string is evaluated as a Python expression and ``"lin_<value>"`` for ``learning_rate``,
    ``clip_range`` or ``clip_range_vf`` decays linearly from value to 0.

    :param overrides: keys that replace the entry's (see :func:`read_entry`)
    :raises ValueError: naming the file, the env and the key, for a key only the launcher applies or a bad schedule
    """
    from stable_baselines3.common.utils import LinearSchedule

    path, entry = read_entry(env_id, config, overrides)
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


def zoo_env_kwargs(env_id: str, config: str | Path | None = None, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``env_kwargs`` of the env's entry in ``config`` (default: the shipped ``zoo_configs/mcppo.yml``)."""
    return dict(read_entry(env_id, config, overrides)[1].get("env_kwargs") or {})


def classes_with_kwargs(value: Any) -> list[tuple[str, Any, dict[str, Any]]]:
    """
    The classes of an entry's ``callback`` or ``env_wrapper`` in rl_zoo3's format (a class path, a
    ``{class path: keyword arguments}``, or a list of them), imported: ``(path as written, class, kwargs)`` each.

    :raises ValueError: for a value in another format or a path that imports no class
    """
    if value is None:
        return []
    found = []
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
        elif isinstance(item, dict):
            raise ValueError(f"{item!r}: expected one class path with its keyword arguments (check the indentation)")
        else:
            name, kwargs = item, {}
        if isinstance(name, type):
            found.append((name.__name__, name, dict(kwargs or {})))
            continue
        module, _, attribute = str(name).rpartition(".")
        try:
            cls = getattr(importlib.import_module(module), attribute)
        except (ImportError, AttributeError, ValueError):
            raise ValueError(
                f"{name!r} is not an importable class path (expected e.g. sb3_multicritic.common.callbacks.InfoRatesCallback)"
            ) from None
        found.append((str(name), cls, dict(kwargs or {})))
    return found


def pop_callbacks(hyperparams: dict[str, Any]) -> list["BaseCallback"]:
    """
    Remove the ``callback`` key of an entry from ``hyperparams`` and build its callbacks as rl_zoo3 does (a class
    path, or a list of class paths or ``{class path: keyword arguments}``).
    """
    return [cls(**kwargs) for _, cls, kwargs in classes_with_kwargs(hyperparams.pop("callback", None))]


def wrapper_class(value: Any) -> Any:
    """The ``env_wrapper`` of an entry as rl_zoo3's ``get_wrapper_class`` builds it: a function wrapping an env in
    each wrapper in turn, None for none."""
    wrappers = classes_with_kwargs(value)
    if not wrappers:
        return None

    def wrap(env: "gym.Env") -> "gym.Env":
        for _, cls, kwargs in wrappers:
            env = cls(env, **kwargs)
        return env

    return wrap


@dataclass
class TrainingSetup:
    """How an entry's training env is built (the rl_zoo3 keys that are not the algorithm's arguments)."""

    n_envs: int = 4
    vectorization_mode: str = "sync"
    #: the batched env's info keys that its per-env info dicts get, None for all
    info_keys: list[str] | None = None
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
            info_keys=self.info_keys,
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
    model_kwargs = {key: value for key, value in hyperparams.items() if key not in SETUP_KEYS}
    normalize = hyperparams.get("normalize", False)
    if normalize:  # rl_zoo3: true, or VecNormalize's arguments; the discount is the algorithm's
        normalize = dict(normalize) if isinstance(normalize, dict) else {}
        if "gamma" in model_kwargs:
            normalize["gamma"] = model_kwargs["gamma"]
    setup = TrainingSetup(
        n_envs=int(hyperparams.get("n_envs", 4)),
        vectorization_mode=hyperparams.get("vectorization_mode", "sync"),
        info_keys=hyperparams.get("info_keys"),
        normalize=normalize or None,
        env_wrapper=wrapper_class(hyperparams.get("env_wrapper")),
        monitor_kwargs=dict(hyperparams.get("monitor_kwargs") or {}),
        callbacks=pop_callbacks({"callback": hyperparams.get("callback")}),
    )
    return model_kwargs, setup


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
    "info_keys",  # ours: with the batched env, the info keys of its per-env dicts (default: all)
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

    import quad_envs  # noqa: F401  (registers the quadcopter env ids)

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No hyperparameter file at {path}")
    entries = yaml.safe_load(path.read_text()) or {}
    if not isinstance(entries, dict):
        raise ValueError(f"{path}: expected a mapping from env ids to hyperparameters, got {type(entries).__name__}")
    for env_id, entry in entries.items():
        if env_id not in gym.registry and ":" not in env_id:
            raise ValueError(f"{path}: env id {env_id!r} is not registered (known ids include {sorted(gym.registry)[:5]} ...)")
        validate_entry(path, env_id, entry or {}, algo)
    return entries


def validate_entry(where: str | Path, env_id: str, entry: dict[str, Any], algo: str) -> None:
    """
    Check one entry (see :func:`validate_config`).

    :param where: what the entry is, for the errors (its file)
    :raises ValueError: naming ``where``, the env id, the key and what is expected
    """
    algorithm = algorithm_class(algo)
    parameters = inspect.signature(algorithm.__init__).parameters
    for key, value in entry.items():
        if key not in parameters and key not in ZOO_KEYS:
            raise ValueError(
                f"{where}: {env_id}: unknown key {key!r}; expected an argument of {algorithm.__name__} "
                f"or one of rl_zoo3's keys {sorted(ZOO_KEYS)}"
            )
        default = parameters[key].default if key in parameters else None
        expected = _expected_type(default)
        if key not in ZOO_KEYS and expected is not None and not _matches(value, expected):
            raise ValueError(
                f"{where}: {env_id}: {key}={value!r} has type {type(value).__name__}, expected {expected.__name__}"
            )
    _check_callbacks(where, env_id, entry.get("callback"))
    _check_info_keys(where, env_id, entry)
    for key, allowed in (("critic", CRITIC_MODES), ("ratio", RATIO_MODES)):
        if key in entry and key in parameters and entry[key] not in allowed:
            raise ValueError(f"{where}: {env_id}: {key}={entry[key]!r}, expected one of {allowed}")


def algorithm_class(algo: str) -> type:
    """The class of an rl_zoo3 algorithm name: ``mcppo`` (MultiCriticPPO) and ``ppo`` without rl_zoo3, any other
    through rl_zoo3's ``ALGOS`` (the ``[zoo]`` extra)."""
    if algo == "mcppo":
        from sb3_multicritic.ppo_multicritic import MultiCriticPPO

        return MultiCriticPPO
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    from sb3_multicritic.common.joint_envs import require

    algos = require("rl_zoo3.utils", "zoo").ALGOS
    if algo not in algos:
        raise ValueError(f"unknown algorithm {algo!r}: expected mcppo or one of rl_zoo3's {sorted(algos)}")
    return algos[algo]


def _check_info_keys(path: str | Path, env_id: str, entry: dict[str, Any]) -> None:
    """``info_keys``, where given, a list of info keys of an entry on the batched env."""
    if "info_keys" not in entry:
        return
    keys = entry["info_keys"]
    if not isinstance(keys, list) or not all(isinstance(key, str) for key in keys):
        raise ValueError(f"{path}: {env_id}: info_keys={keys!r}, expected a list of info keys (e.g. [is_success])")
    if entry.get("vectorization_mode", "sync") != "vector_entry_point":
        raise ValueError(
            f"{path}: {env_id}: info_keys selects the keys of the batched env's per-env infos: it needs "
            "vectorization_mode: vector_entry_point"
        )


def _check_callbacks(path: str | Path, env_id: str, callbacks: Any) -> None:
    """Every ``callback`` of an entry an importable class, called with arguments it takes (as rl_zoo3 will)."""
    try:
        found = classes_with_kwargs(callbacks)
    except ValueError as error:
        raise ValueError(f"{path}: {env_id}: callback {error}") from None
    for name, cls, kwargs in found:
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
