"""Reward-vector plumbing: reading per-component rewards and alive masks from step infos."""

from collections.abc import Sequence
from typing import Any

import numpy as np

#: The info key of MO-Gymnasium's vector reward, the fallback of ``reward_key``.
MO_GYMNASIUM_KEY = "vector_reward"


def find_reward_vector(info: dict[str, Any], reward_key: str) -> np.ndarray | None:
    """
    The reward vector of one step, from ``info[reward_key]`` or else MO-Gymnasium's ``info["vector_reward"]``.

    :param info: the info dict of one env step
    :param reward_key: the preferred key
    :return: the vector as float32, or None when neither key is present
    """
    value = info.get(reward_key)
    if value is None:
        value = info.get(MO_GYMNASIUM_KEY)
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
            raise ValueError(f"Env {env_idx} returned info[{reward_key!r}] = {vector.tolist()}: NaN or inf in the reward vector")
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
