"""Any Gymnasium ``VectorEnv`` as an SB3 ``VecEnv`` (SB3 has no such adapter)."""

import importlib
import inspect
import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from sb3_multicritic.common.wrappers import episode_vector_info

#: An SB3 VecEnv's spaces are one env's, a Gymnasium VectorEnv's the batch's.
_SINGLE_SPACES = {"observation_space": "single_observation_space", "action_space": "single_action_space"}


class GymnasiumVecEnv(VecEnv):
    """
    A Gymnasium ``VectorEnv`` (e.g. ``gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point")``)
    as an SB3 ``VecEnv``, the way ``DummyVecEnv`` over ``Monitor``-wrapped envs presents its envs:

    - same-step autoreset: the observation of an env whose episode ended is the next episode's first, the last one
      is ``info["terminal_observation"]``, the info is the last step's (Gymnasium's ``final_info``), the new
      episode's goes to ``reset_infos``, ``info["TimeLimit.truncated"]`` marks a time limit (an env in
      Gymnasium's next-step autoreset mode is refused: its ``step`` after an end resets instead of stepping);
    - one info dict per env, each array of the vector env's infos taken at that env's row (keys whose mask
      ``_key`` is False for the env are left out); at an episode's end ``info["episode"]`` (Monitor's ``r``,
      ``l``, ``t``) and, where the infos hold a ``reward_key`` vector, ``info["episode_vector"]``, its return;
    - ``seed(s)`` seeds env i with ``s + i`` at the next reset; ``reset_infos`` are the reset's per-env infos;
    - ``get_attr`` and ``env_method`` reach the vector env: a value (or a method's result) with one row per env is
      taken at each env's row, anything else is the same for every env.

    It is a :class:`~sb3_multicritic.common.type_aliases.StepArraysSource`: besides the per-env dicts,
    :attr:`step_arrays` holds the last step's per-agent info arrays in one piece (the
    ``reward_key`` vectors and ``alive``, (n_envs, n_agents), the ended envs' rows their last step's), and
    :attr:`reset_arrays` those of the envs' current episodes' first infos: a trainer reads them instead of
    parsing one dict per env (:class:`~sb3_multicritic.MultiCriticPPO` does, when the infos it got are
    :attr:`step_infos`, i.e. no wrapper replaced them).

    Each env's dict costs a few microseconds per key (a row of every array, then its release): 256 envs of the
    navigation env's 18 keys take longer than the batched env's step. ``info_keys`` names the keys the dicts get,
    for a trainer that reads the arrays (:attr:`step_arrays`) and what SB3 needs (``is_success``; ``episode``,
    ``terminal_observation`` and ``TimeLimit.truncated`` are added whatever it says).

    :param vector_env: the Gymnasium vector env
    :param reward_key: info key of the reward vector, whose episode return goes to ``info["episode_vector"]``
    :param info_keys: the vector env's info keys that each env's dict gets (None: all of them)
    """

    #: The per-agent info keys kept as arrays (besides ``reward_key``).
    array_keys = ("alive",)

    def __init__(
        self, vector_env: gym.vector.VectorEnv, reward_key: str = "reward_vector", info_keys: Sequence[str] | None = None
    ):
        if isinstance(info_keys, str) or not (info_keys is None or all(isinstance(key, str) for key in info_keys)):
            raise ValueError(f"info_keys must be None (every key) or a sequence of info keys, got {info_keys!r}")
        mode = vector_env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"GymnasiumVecEnv needs a vector env in same-step autoreset mode (metadata['autoreset_mode'] = "
                f"AutoresetMode.SAME_STEP), got {mode}: make it with gymnasium.make_vec(..., vector_kwargs="
                "{'autoreset_mode': AutoresetMode.SAME_STEP}) or a vector entry point that resets in the same step"
            )
        self.vector_env = vector_env
        self.reward_key = reward_key
        self.info_keys = None if info_keys is None else frozenset(info_keys)
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions: np.ndarray | None = None
        self._episode_returns = np.zeros(self.num_envs)
        self._episode_vectors: np.ndarray | None = None
        self._episode_lengths = np.zeros(self.num_envs, dtype=int)
        self._start_time = time.time()
        self.step_infos: list[dict[str, Any]] | None = None
        self.step_arrays: dict[str, np.ndarray] = {}
        self.reset_arrays: dict[str, np.ndarray] = {}

    def _agent_arrays(self, infos: dict[str, Any]) -> dict[str, np.ndarray]:
        """The per-agent arrays (one row per env) of a vector env's infos, among ``reward_key`` and :attr:`array_keys`."""
        arrays = {}
        for key in (self.reward_key, *self.array_keys):
            value = infos.get(key)
            if isinstance(value, np.ndarray) and value.ndim == 2 and len(value) == self.num_envs and f"_{key}" not in infos:
                arrays[key] = value
        return arrays

    def _split_infos(
        self, infos: dict[str, Any], rows: np.ndarray | None = None, only: frozenset[str] | None = None
    ) -> list[dict[str, Any]]:
        """
        One info dict per env from the vector env's dict of arrays (Gymnasium's ``_key`` masks honoured), or per env
        of ``rows`` only, with the keys ``only`` only (None: all).
        """
        n = self.num_envs
        count = n if rows is None else len(rows)
        keys, columns, masked = [], [], []
        for key, value in infos.items():
            if key.startswith("_") or key in ("final_obs", "final_info") or (only is not None and key not in only):
                continue
            if isinstance(value, dict):
                column = self._split_infos(value, rows)
            elif isinstance(value, np.ndarray) and value.ndim > 0 and len(value) == n:
                column = list(value if rows is None else value[rows])
            else:
                column = [value] * count
            mask = infos.get(f"_{key}")
            if mask is None:
                keys.append(key)
                columns.append(column)
            else:
                masked.append((key, column, np.flatnonzero(mask if rows is None else np.asarray(mask)[rows])))
        per_env = [dict(zip(keys, row)) for row in zip(*columns)] if keys else [{} for _ in range(count)]
        for key, column, where in masked:
            for i in where:
                per_env[i][key] = column[i]
        return per_env

    def reset(self) -> VecEnvObs:
        seeds = (
            None
            if all(seed is None for seed in self._seeds)
            else [s if s is not None else np.random.randint(2**31) for s in self._seeds]
        )
        options = self._options[0] if self._options[0] else None
        obs, infos = self.vector_env.reset(seed=seeds, options=options)
        self.reset_infos = self._split_infos(infos, only=self.info_keys)
        self.reset_arrays = {key: value.copy() for key, value in self._agent_arrays(infos).items()}  # updated in place
        self.step_infos, self.step_arrays = None, {}
        self._reset_seeds()
        self._reset_options()
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0
        self._episode_vectors = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, infos = self.vector_env.step(self._actions)
        dones = np.logical_or(terminated, truncated)
        per_env = self._split_infos(infos, only=self.info_keys)
        arrays = self._agent_arrays(infos)
        if dones.any():  # the ended envs' rows are their next episode's reset; the step's are the final info
            final_info = infos.get("final_info", {})
            ended = np.flatnonzero(dones)
            for i, final in zip(ended, self._split_infos(final_info, ended, self.info_keys)):
                self.reset_infos[i], per_env[i] = per_env[i], final
            final_arrays = self._agent_arrays(final_info)
            for key, value in list(arrays.items()):
                reset_rows = self.reset_arrays.get(key)
                if reset_rows is None or reset_rows.shape != value.shape:
                    reset_rows = self.reset_arrays[key] = value.copy()
                reset_rows[ended] = value[ended]
                if key in final_arrays:
                    arrays[key] = np.where(dones[:, None], final_arrays[key], value)
                else:
                    del arrays[key]  # no final value to give: the trainer reads the dicts
        self.step_infos, self.step_arrays = per_env, arrays
        for info, time_limit in zip(per_env, (np.asarray(truncated) & ~np.asarray(terminated)).tolist()):
            info["TimeLimit.truncated"] = time_limit
        self._episode_returns += rewards
        self._episode_lengths += 1
        vectors = arrays.get(self.reward_key)
        if vectors is None and self.reward_key in per_env[0]:  # not one array (e.g. masked): the dicts'
            vectors = np.array([info[self.reward_key] for info in per_env]).reshape(self.num_envs, -1)
        if vectors is not None:
            vectors = np.asarray(vectors, dtype=np.float64)
            if self._episode_vectors is None or self._episode_vectors.shape != vectors.shape:
                self._episode_vectors = np.zeros_like(vectors)
            self._episode_vectors += vectors
        if dones.any():
            final_obs = infos.get("final_obs")
            elapsed = round(time.time() - self._start_time, 6)
            for i in np.flatnonzero(dones):
                info = per_env[i]
                info["terminal_observation"] = final_obs[i] if final_obs is not None else None
                info["episode"] = {
                    "r": round(float(self._episode_returns[i]), 6),
                    "l": int(self._episode_lengths[i]),
                    "t": elapsed,
                }
                if self._episode_vectors is not None:
                    info["episode_vector"] = episode_vector_info(self._episode_vectors[i], int(self._episode_lengths[i]))
                    self._episode_vectors[i] = 0.0
                self._episode_returns[i] = 0.0
                self._episode_lengths[i] = 0
        return obs, np.asarray(rewards, dtype=np.float32), dones, per_env

    def close(self) -> None:
        self.vector_env.close()

    def _rows(self, value: Any, indices: Iterable[int]) -> list[Any]:
        if isinstance(value, np.ndarray) and value.ndim > 0 and len(value) == self.num_envs:
            return [value[i] for i in indices]
        return [value for _ in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        attr_name = _SINGLE_SPACES.get(attr_name, attr_name)
        return self._rows(getattr(self.vector_env, attr_name), self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(f"set_attr({attr_name!r}) on some envs only: a vector env has one attribute for all its envs")
        setattr(self.vector_env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
        return self._rows(result, self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def has_attr(self, attr_name: str) -> bool:
        try:
            getattr(self.vector_env, attr_name)
        except AttributeError:
            return False
        return True

    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError("GymnasiumVecEnv does not render: render a single env of the same id")

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


#: ``vectorization_mode`` values of :func:`make_vec_env_from_id`: SB3's DummyVecEnv, or the id's own batched env.
VECTORIZATION_MODES = ("sync", "vector_entry_point")


def make_vec_env_from_id(
    env_id: str,
    n_envs: int,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    vectorization_mode: str = "sync",
    wrapper_class: Callable[[gym.Env], gym.Env] | None = None,
    monitor_kwargs: dict[str, Any] | None = None,
    info_keys: Sequence[str] | None = None,
) -> VecEnv:
    """
    The training VecEnv of an env id: SB3's ``make_vec_env`` (``DummyVecEnv`` of ``Monitor``-wrapped envs, each
    then wrapped with ``wrapper_class``) with ``vectorization_mode="sync"``, or with ``"vector_entry_point"`` the
    id's batched env (``gymnasium.make_vec(env_id, n_envs, vectorization_mode="vector_entry_point", **env_kwargs)``)
    in :class:`GymnasiumVecEnv` (``info_keys``: the info keys of its per-env dicts, None for all); env i is seeded
    with ``seed + i`` either way.

    :raises ValueError: naming ``vectorization_mode`` when it is unknown or the id has no vector entry point,
        ``wrapper_class`` or ``monitor_kwargs`` with the batched env (it has no single envs to wrap) and
        ``info_keys`` without it
    """
    from stable_baselines3.common.env_util import make_vec_env

    if vectorization_mode not in VECTORIZATION_MODES:
        raise ValueError(f"Unknown vectorization_mode {vectorization_mode!r}: expected one of {VECTORIZATION_MODES}")
    if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
        raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
    _register_namespace(env_id)
    if vectorization_mode == "sync":
        if info_keys is not None:
            raise ValueError(
                "info_keys selects the keys of the batched env's per-env infos: vectorization_mode='sync' (DummyVecEnv, "
                "each env's own info) takes none"
            )
        with naming_env_kwargs(env_id, env_kwargs):
            return make_vec_env(
                env_id,
                n_envs=n_envs,
                seed=seed,
                env_kwargs=env_kwargs,
                wrapper_class=wrapper_class,
                monitor_kwargs=monitor_kwargs,
            )
    if wrapper_class is not None or monitor_kwargs:
        raise ValueError(
            f"vectorization_mode='vector_entry_point' steps {env_id} as one batched env: it has no single envs for an "
            "env_wrapper or monitor_kwargs; use vectorization_mode='sync' with them"
        )
    if gym.spec(env_id).vector_entry_point is None:
        raise ValueError(
            f"vectorization_mode='vector_entry_point': {env_id} has no vector entry point (no batched env); "
            "use vectorization_mode='sync'"
        )
    venv = GymnasiumVecEnv(make_batched_env(env_id, n_envs, env_kwargs), info_keys=info_keys)
    venv.seed(seed)
    return venv


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, **make_kwargs: Any) -> gym.Env:
    """
    ``gymnasium.make(env_id, **make_kwargs, **env_kwargs)``; an argument the env does not take raises a TypeError
    naming it and the env's arguments (:func:`env_arguments`).
    """
    _register_namespace(env_id)
    with naming_env_kwargs(env_id, env_kwargs):
        return gym.make(env_id, **make_kwargs, **(env_kwargs or {}))


def make_batched_env(env_id: str, n_envs: int, env_kwargs: dict[str, Any] | None = None) -> gym.vector.VectorEnv:
    """
    ``gymnasium.make_vec(env_id, n_envs, vectorization_mode="vector_entry_point", **env_kwargs)``, the id's batched
    env (callers check that it has one); arguments it does not take are named as in :func:`make_env`.
    """
    _register_namespace(env_id)
    with naming_env_kwargs(env_id, env_kwargs):
        return gym.make_vec(env_id, num_envs=int(n_envs), vectorization_mode="vector_entry_point", **(env_kwargs or {}))


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any] | None = None) -> None:
    """
    Build the env ``env_id`` with ``env_kwargs``, reset it once and close it, so that an unknown id, an argument it
    does not take or an impossible setting raises before any work (:func:`make_env`).
    """
    env = make_env(env_id, env_kwargs)
    try:
        env.reset(seed=0)
    finally:
        env.close()


def env_arguments(env_id: str) -> list[str]:
    """
    The keyword arguments the env ``env_id`` takes: those of its entry point's signature and, where that passes
    ``**kwargs`` on to a ``task_class`` (the quad_envs fleets), the task's (empty when the entry point is not a class).
    """
    _register_namespace(env_id)
    entry_point = gym.spec(env_id).entry_point
    if isinstance(entry_point, str):
        module, _, name = entry_point.partition(":")
        entry_point = getattr(__import__(module, fromlist=[name]), name)
    names: list[str] = []
    classes = [(entry_point, False)] if inspect.isclass(entry_point) else []
    if getattr(entry_point, "task_class", None) is not None:
        classes.append((entry_point.task_class, True))  # its arguments without default (n_envs, physics) are the env's
    for cls, settings_only in classes:
        for base in cls.__mro__:
            if "__init__" not in vars(base) or base in (object, gym.Env):
                continue
            for parameter in list(inspect.signature(base.__init__).parameters.values())[1:]:
                keyword = parameter.kind in (parameter.POSITIONAL_OR_KEYWORD, parameter.KEYWORD_ONLY)
                if keyword and parameter.name not in names and not (settings_only and parameter.default is parameter.empty):
                    names.append(parameter.name)
    return names


def _register_namespace(env_id: str) -> None:
    """Import the package named by the namespace of ``env_id`` (``quad_envs/...``) if nothing registered it yet."""
    namespace = env_id.split("/")[0] if "/" in env_id else None
    if namespace is not None and all(spec.namespace != namespace for spec in gym.registry.values()):
        try:
            importlib.import_module(namespace)
        except ImportError:
            pass  # gym.make names the missing namespace


@contextmanager
def naming_env_kwargs(env_id: str, env_kwargs: dict[str, Any] | None) -> Iterator[None]:
    """Re-raise Python's "got an unexpected keyword argument" from an env's constructor with the env's arguments."""
    try:
        yield
    except TypeError as error:
        unexpected = re.search(r"unexpected keyword argument '(\w+)'", str(error))
        if unexpected is None:
            raise
        try:
            accepted = ", ".join(env_arguments(env_id)) or "none found"
        except (ValueError, TypeError, AttributeError, ImportError):
            accepted = "see its docstring"
        raise TypeError(
            f"{env_id} takes no argument {unexpected.group(1)!r} (env kwargs {env_kwargs}); its arguments: {accepted}"
        ) from error
