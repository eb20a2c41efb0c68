"""Reward-vector plumbing: reading per-component rewards and alive masks from step infos, and wrapping
MO-Gymnasium's vector-reward envs into the project's convention (scalar reward, vector in info)."""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

#: The info key of MO-Gymnasium's vector reward, the fallback of ``reward_key``.
MO_GYMNASIUM_KEY = "vector_reward"


def reward_vector_value(info: dict[str, Any], reward_key: str) -> Any:
    """
    The one lookup of the reward vector in an info dict (of one env, or of a Gymnasium ``VectorEnv`` with an env
    axis): ``info[reward_key]``, else MO-Gymnasium's ``info["vector_reward"]``, else None. A key present with the
    value None counts as absent.
    """
    value = info.get(reward_key)
    return info.get(MO_GYMNASIUM_KEY) if value is None else value


def find_reward_vector(info: dict[str, Any], reward_key: str) -> np.ndarray | None:
    """
    The reward vector of one step (:func:`reward_vector_value`), flat, as float32.

    :param info: the info dict of one env step
    :param reward_key: the preferred key
    :return: the vector as float32, or None when neither key is present
    """
    value = reward_vector_value(info, reward_key)
    return None if value is None else np.asarray(value, dtype=np.float32).reshape(-1)


def reward_vectors_from_infos(infos: Sequence[dict[str, Any]], reward_key: str, n_critics: int) -> np.ndarray:
    """
    Stack and validate the reward vectors of one vectorized step.

    :param infos: one info dict per env
    :param reward_key: key of the reward vector in info
    :param n_critics: expected length of each vector
    :return: array of shape (n_envs, n_critics)
    :raises ValueError: a vector is missing, has another length, or holds NaN or inf
    """
    try:
        vectors = np.array([info[reward_key] for info in infos], dtype=np.float32)
    except (KeyError, ValueError):
        vectors = None  # a missing key or ragged lengths: find which env, below
    if vectors is not None and vectors.shape == (len(infos), n_critics) and np.isfinite(vectors).all():
        return vectors
    return _explain_bad_reward_vectors(infos, reward_key, n_critics)


def _explain_bad_reward_vectors(infos: Sequence[dict[str, Any]], reward_key: str, n_critics: int) -> np.ndarray:
    """The slow path of :func:`reward_vectors_from_infos`: one env at a time, with the fallback key."""
    rows = []
    for env_idx, info in enumerate(infos):
        vector = find_reward_vector(info, reward_key)
        if vector is None:
            raise ValueError(
                f"Env {env_idx} returned no reward vector: expected info[{reward_key!r}] (or MO-Gymnasium's "
                f"info[{MO_GYMNASIUM_KEY!r}]) holding {n_critics} per-component rewards, got info keys {sorted(info)}. "
                "Wrap the env so that it reports its reward vector, or use critic='single'."
            )
        if vector.shape != (n_critics,):
            raise ValueError(
                f"Env {env_idx} returned info[{reward_key!r}] of shape {vector.shape}, expected ({n_critics},): "
                f"one reward per critic (n_critics={n_critics}). The length must stay the same at every step."
            )
        if not np.all(np.isfinite(vector)):
            raise ValueError(
                f"Env {env_idx} returned info[{reward_key!r}] = {vector.tolist()}: NaN or inf in the reward vector"
            )
        rows.append(vector)
    return np.stack(rows)


def alive_from_infos(infos: Sequence[dict[str, Any]], n_agents: int) -> np.ndarray:
    """
    The alive masks of one vectorized step, shape (n_envs, n_agents); see :func:`alive_from_info`.

    :param infos: one info dict per env
    :param n_agents: number of components
    """
    if all("alive" not in info for info in infos):
        return np.ones((len(infos), n_agents), dtype=bool)
    return np.stack([alive_from_info(info, n_agents) for info in infos])


def alive_from_info(info: dict[str, Any], n_agents: int) -> np.ndarray:
    """
    The alive mask of one step: ``info["alive"]``, one boolean per component; absent means all alive.

    :param info: the info dict of one env step (or reset)
    :param n_agents: number of components
    :return: boolean array of shape (n_agents,)
    """
    alive = info.get("alive")
    if alive is None:
        return np.ones(n_agents, dtype=bool)
    alive = np.asarray(alive, dtype=bool).reshape(-1)
    if alive.shape != (n_agents,):
        raise ValueError(f"info['alive'] has shape {alive.shape}, expected ({n_agents},): one boolean per component")
    return alive


def episode_vector_info(vector_return: np.ndarray, length: int) -> dict[str, Any]:
    """The per-episode vector return, kept apart from SB3 Monitor's ``info["episode"]``."""
    return {"r": vector_return.copy(), "l": length}


class VectorRewardWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    An env with a vector reward (MO-Gymnasium's convention) seen as a scalar-reward env with the vector in info.

    The scalar reward is ``weights @ vector``; the vector goes to ``info[info_key]``, and at the end of each episode
    the vector return goes to ``info["episode_vector"]`` (``{"r": ..., "l": ...}``, apart from SB3 Monitor's
    ``info["episode"]``). An env already wrapped by MO-Gymnasium's ``LinearReward`` (scalar reward, the vector in
    ``info["vector_reward"]``) is accepted too.

    :param env: the env; it must declare ``reward_space`` (MO-Gymnasium envs do)
    :param weights: the weight of each component in the scalar reward (default: all ones, the plain sum)
    :param info_key: the info key of the vector, ``"reward_vector"`` as MultiCriticPPO expects
    """

    def __init__(self, env: gym.Env, weights: Sequence[float] | None = None, info_key: str = "reward_vector"):
        gym.utils.RecordConstructorArgs.__init__(self, weights=weights, info_key=info_key)
        gym.Wrapper.__init__(self, env)
        try:
            reward_space = env.get_wrapper_attr("reward_space")
        except AttributeError:
            reward_space = None
        if reward_space is None or not hasattr(reward_space, "shape") or len(reward_space.shape) != 1:
            raise ValueError(
                f"VectorRewardWrapper needs an env with a vector reward declared by a 1-D reward_space (as MO-Gymnasium "
                f"envs have); {env} declares reward_space={reward_space!r}"
            )
        self.reward_space = reward_space
        k = reward_space.shape[0]
        self.weights = np.ones(k) if weights is None else np.asarray(weights, dtype=np.float64)
        if self.weights.shape != (k,) or not np.all(np.isfinite(self.weights)):
            raise ValueError(f"weights must be {k} finite numbers (one per reward component), got {weights!r}")
        self.info_key = info_key
        self._episode_return = np.zeros(k)
        self._episode_length = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._episode_return = np.zeros_like(self._episode_return)
        self._episode_length = 0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        vector = np.asarray(
            info[MO_GYMNASIUM_KEY] if np.ndim(reward) == 0 and MO_GYMNASIUM_KEY in info else reward, dtype=np.float32
        )
        if vector.shape != self.reward_space.shape:
            raise ValueError(
                f"The env returned a reward of shape {vector.shape}, expected a vector of shape {self.reward_space.shape} "
                f"(its reward_space), or a scalar reward with info[{MO_GYMNASIUM_KEY!r}] (MO-Gymnasium's LinearReward)"
            )
        info = {**info, self.info_key: vector}
        self._episode_return += vector
        self._episode_length += 1
        if terminated or truncated:
            info["episode_vector"] = episode_vector_info(self._episode_return, self._episode_length)
        return obs, float(self.weights @ vector), terminated, truncated, info
