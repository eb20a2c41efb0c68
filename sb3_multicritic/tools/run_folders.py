"""
Readers of what a training left on disk: a run's logged rows (every attempt's ``progress.csv``, or the lean
``progress.csv.gz`` that :func:`thin_log` makes of it for committing), the zip and the algorithm it was saved by, the
VecNormalize statistics beside it, and the env id and env arguments of an rl_zoo3 log folder or a grid run folder.
"""

import csv
import gzip
import io
import json
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from sb3_multicritic.common.evaluation import evaluation_env_kwargs

#: The columns of a log that thinning keeps in every row: the step counts and every ``rollout/*`` column (the
#: aggregated reward, similarity, episode length and per-agent returns that the report, its plateau table and its
#: figures read, and the value quality of fleets that change); the other ``train/*`` diagnostics are kept every
#: ``train_every``-th row.
EVERY_ROW_PREFIXES = ("time/", "rollout/", "train/join_", "train/absent_value_drift")


def _log_text(path: Path) -> str:
    return gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()


def progress_rows(run_folder: str | Path) -> list[dict[str, float]]:
    """A run's logged rows over all its attempts (``progress.csv`` or its lean ``progress.csv.gz``), in step order
    (a resumed run has several attempts)."""
    rows = []
    for attempt in sorted(Path(run_folder).glob("logs/attempt_*")):
        logs = [attempt / "progress.csv", attempt / "progress.csv.gz"]
        for path in [log for log in logs if log.is_file()][:1]:
            reader = csv.DictReader(io.StringIO(_log_text(path), newline=""))
            rows += [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in reader]
    return sorted(rows, key=lambda row: row.get("time/total_timesteps", 0.0))


def thin_log(path: str | Path, train_every: int = 10) -> Path:
    """
    The lean form of a ``progress.csv`` for committing: every row of :data:`EVERY_ROW_PREFIXES`' columns, the other
    columns (``train/*``) in every ``train_every``-th row and the last, values as logged, gzip-compressed into
    ``progress.csv.gz`` beside it (written atomically, then the CSV is removed).

    :return: the path of ``progress.csv.gz``
    """
    path = Path(path)
    reader = csv.DictReader(io.StringIO(path.read_text(), newline=""))
    rows, columns = list(reader), list(reader.fieldnames or [])
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for index, row in enumerate(rows):
        keep = index % train_every == 0 or index == len(rows) - 1
        writer.writerow({key: value if keep or key.startswith(EVERY_ROW_PREFIXES) else "" for key, value in row.items()})
    target = path.with_name(path.name + ".gz")
    temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    temporary.write_bytes(gzip.compress(buffer.getvalue().encode(), compresslevel=9, mtime=0))
    os.replace(temporary, target)
    path.unlink()
    return target


def load_model(path: str | Path) -> BaseAlgorithm:
    """
    Load a zip saved by :class:`~sb3_multicritic.MultiCriticPPO` or SB3's PPO; the class is read from the zip's saved
    data (MultiCriticPPO saves its ``critic`` and ``reward_key``).

    :raises FileNotFoundError: no file at ``path``
    :raises ValueError: naming the file, when it is no zip saved by Stable-Baselines3
    """
    from stable_baselines3 import PPO

    from sb3_multicritic.ppo_multicritic import MultiCriticPPO

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No model file at {path}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a model zip saved by Stable-Baselines3 (not a zip file)")
    with zipfile.ZipFile(path) as archive:
        if "data" not in archive.namelist():
            raise ValueError(f"{path} is not a model zip saved by Stable-Baselines3 (no 'data' entry)")
        try:
            data = json.loads(archive.read("data"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ValueError(f"{path}: its 'data' entry is not the JSON Stable-Baselines3 writes ({error})") from None
    algo = MultiCriticPPO if isinstance(data, dict) and {"critic", "reward_key"} <= data.keys() else PPO
    return algo.load(path)


def vec_normalize_beside(model_path: str | Path) -> VecNormalize | None:
    """
    The VecNormalize statistics saved with a zip, if any: ``<name>_vecnormalize.pkl`` beside it (our atomic saves) or
    ``<folder>/<env>/vecnormalize.pkl`` (an rl_zoo3 log folder), without an env (:meth:`VecNormalize.normalize_obs`).
    """
    from sb3_multicritic.common.checkpoints import vecnormalize_path

    model_path = Path(model_path)
    for candidate in (vecnormalize_path(model_path), model_path.parent / model_path.stem / "vecnormalize.pkl"):
        if candidate.is_file():
            with open(candidate, "rb") as file:
                statistics = pickle.load(file)
            statistics.training = False
            return statistics
    return None


def saved_env(model_path: str | Path) -> tuple[str, dict[str, Any]] | None:
    """
    The env id and env arguments a zip was trained with, from its folder: a grid run folder (``config.json``) or an
    rl_zoo3 log folder (``<env>/config.yml``, which holds the env_kwargs trained with, and ``<env>/args.yml``, the
    command line's, which rl_zoo3 put in place of the entry's); None when the folder holds neither.
    """
    import yaml

    folder = Path(model_path).parent
    grid_config = folder / "config.json"
    if grid_config.is_file():
        config = json.loads(grid_config.read_text())
        if "env_id" in config:
            return config["env_id"], {**config.get("env_kwargs", {}), "n_drones": config["n_drones"]}
    zoo_folder = folder / Path(model_path).stem
    if (zoo_folder / "args.yml").is_file():
        with open(zoo_folder / "args.yml") as file:
            args = yaml.load(file, Loader=yaml.UnsafeLoader)  # rl_zoo3 writes an OrderedDict
        env_kwargs: dict[str, Any] = {}
        if (zoo_folder / "config.yml").is_file():
            with open(zoo_folder / "config.yml") as file:
                env_kwargs.update(dict(yaml.load(file, Loader=yaml.UnsafeLoader)).get("env_kwargs") or {})
        env_kwargs.update(args.get("env_kwargs") or {})
        return str(args["env"]), env_kwargs
    return None


def require_matching_spaces(
    model: BaseAlgorithm, env: gym.Env | gym.vector.VectorEnv, model_path: Path, env_id: str, env_kwargs: dict
) -> None:
    """
    :raises ValueError: naming both sides when the model was trained on other observation or action spaces (an env
        built with other arguments, e.g. another ``n_drones`` or ``observe_neighbors``)
    """
    observation_space = getattr(env, "single_observation_space", env.observation_space)  # a VectorEnv: one env's
    action_space = getattr(env, "single_action_space", env.action_space)
    if model.observation_space != observation_space or model.action_space != action_space:
        raise ValueError(
            f"{model_path} was trained for observations {model.observation_space} and actions {model.action_space}, "
            f"but {env_id} with {env_kwargs} has {observation_space} and {action_space}: "
            "pass the env arguments it was trained with (--env-kwargs, e.g. n_drones:8 observe_neighbors:3)"
        )


def env_of(model_path: str | Path, env_id: str | None, env_kwargs: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """
    The env to play a zip on: ``env_id`` (default: the one its folder saved, :func:`saved_env`) with the arguments
    its folder saved for that id, the training-only ones at their evaluation values (:func:`evaluation_env_kwargs`),
    updated with ``env_kwargs``.

    :raises ValueError: when no ``env_id`` is given and the folder saved none
    """
    saved = saved_env(model_path)
    if env_id is None:
        if saved is None:
            raise ValueError(
                f"{model_path}: pass --env (its folder holds neither a grid run's config.json nor an rl_zoo3 log's "
                f"{Path(model_path).stem}/args.yml to read the env from)"
            )
        env_id = saved[0]
    trained = saved[1] if saved is not None and saved[0] == env_id else {}
    return env_id, {**evaluation_env_kwargs(env_id, trained), **env_kwargs}
