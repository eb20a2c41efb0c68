"""
The one episode loop of our tools: :func:`evaluate` (SB3's ``evaluate_policy`` with per-component returns,
similarity and rates of info keys), its batched form :func:`evaluate_vector`, and the evaluation settings of an env
(:func:`evaluation_env_kwargs`). Reading what a training left on disk is :mod:`sb3_multicritic.tools.run_folders`.
"""

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecNormalize

from sb3_multicritic.common.metrics import similarity
from sb3_multicritic.common.wrappers import find_reward_vector, reward_vector_value


def evaluate(
    model: Any,
    env: gym.Env,
    episodes: int,
    seed: int | None = 0,
    deterministic: bool = True,
    reward_key: str | None = None,
    vec_normalize: VecNormalize | None = None,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """
    Play ``episodes`` episodes of ``model`` (anything with SB3's ``predict``) on ``env`` (reset seeds ``seed``,
    ``seed + 1``, ...; None: unseeded).

    :param reward_key: info key of the reward vector (default: the model's ``reward_key``, else ``"reward_vector"``;
        MO-Gymnasium's ``"vector_reward"`` and the scalar reward are the fallbacks)
    :param vec_normalize: the training's VecNormalize statistics: observations are normalized with them
    :param callback: called after every reset (``step`` 0, ``reward`` and ``vector`` None) and every step with a dict
        of ``episode``, ``step``, ``obs``, ``reward``, ``vector``, ``info``, ``done``
    :return: ``per_agent_return`` (mean over episodes), ``aggregated_reward``, ``similarity``, ``success_rate``
        (``info["is_success"]`` at the end), ``collision_rate`` (episodes with any ``info["collided"]``),
        ``at_target_rate`` (mean of ``info["at_target"]`` at the end), ``closest_approach`` (the smallest distance
        between two alive drones in an episode, from ``info["positions"]``, mean over episodes; NaN without them),
        ``mean_present`` (the number of agents ``info["alive"]`` says are present, mean over the steps and the
        episodes; NaN without it: with agents that join and leave, ``aggregated_reward / mean_present`` is the
        reward per agent present), ``episode_returns``, ``mean_length``, ``last_info``
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    reward_key = reward_key or getattr(model, "reward_key", None) or "reward_vector"
    returns, successes, collisions, at_target, lengths, closest, present = [], [], [], [], [], [], []
    info: dict[str, Any] = {}
    for episode in range(episodes):
        obs, info = env.reset(seed=None if seed is None else seed + episode)
        total, collided, done, length, nearest, alive = None, False, False, 0, np.inf, 0.0
        if callback is not None:
            callback(dict(episode=episode, step=0, obs=obs, reward=None, vector=None, info=info, done=False))
        while not done:
            seen = obs if vec_normalize is None else vec_normalize.normalize_obs(obs)
            obs, reward, terminated, truncated, info = env.step(model.predict(seen, deterministic=deterministic)[0])
            found = find_reward_vector(info, reward_key)
            vector = np.atleast_1d(np.asarray(reward, dtype=np.float32)) if found is None else found
            vector = vector.astype(np.float64)
            total = vector if total is None else total + vector
            collided |= bool(np.any(info.get("collided", False)))
            nearest = min(nearest, _closest_pair(info))
            alive += float(np.sum(info["alive"])) if "alive" in info else np.nan
            length += 1
            done = terminated or truncated
            if callback is not None:
                callback(dict(episode=episode, step=length, obs=obs, reward=reward, vector=vector, info=info, done=done))
        returns.append(total)
        successes.append(bool(info.get("is_success", False)))
        collisions.append(collided)
        at_target.append(float(np.mean(info["at_target"])) if "at_target" in info else float("nan"))
        lengths.append(length)
        closest.append(nearest)
        present.append(alive / max(length, 1))
    return dict(_summary(returns, successes, collisions, at_target, lengths, closest, present), last_info=info)


def _summary(
    returns: Any, successes: Any, collisions: Any, at_target: Any, lengths: Any, closest: Any, present: Any
) -> dict[str, Any]:
    """The metrics of :func:`evaluate` from one value (one vector for ``returns``) per episode."""
    returns, closest = np.asarray(returns, dtype=np.float64), np.asarray(closest, dtype=np.float64)
    present = np.asarray(present, dtype=np.float64)
    mean_returns = returns.mean(axis=0)
    return dict(
        per_agent_return=mean_returns.tolist(),
        aggregated_reward=float(mean_returns.sum()),
        similarity=similarity(mean_returns),
        success_rate=float(np.mean(successes)),
        collision_rate=float(np.mean(collisions)),
        at_target_rate=float(np.mean(at_target)),
        closest_approach=float(np.mean(np.where(np.isfinite(closest), closest, np.nan))),
        mean_length=float(np.mean(lengths)),
        mean_present=float(np.mean(present)) if np.isfinite(present).all() else float("nan"),
        episode_returns=returns.tolist(),
    )


def evaluate_vector(
    model: Any,
    env: gym.vector.VectorEnv,
    seed: int = 0,
    deterministic: bool = True,
    reward_key: str | None = None,
    vec_normalize: VecNormalize | None = None,
) -> dict[str, Any]:
    """
    :func:`evaluate` on a Gymnasium ``VectorEnv`` with same-step autoreset, all episodes at once: the first episode
    of every env, env e reset with seed ``seed + e`` (``env.num_envs`` episodes). quad_envs' batched envs play the
    episodes of their Bullet env reset with the same seeds, so this is :func:`evaluate` with ``episodes =
    num_envs`` on the Bullet env, to within the simulators' agreement, many times faster (not with a fleet's
    ``absence_seconds``: its service schedule runs on the env's clock, which here all the episodes share).

    :return: the keys of :func:`evaluate` but ``last_info``
    """
    reward_key = reward_key or getattr(model, "reward_key", None) or "reward_vector"
    n = env.num_envs
    obs, info = env.reset(seed=seed)
    running, collided, success = np.ones(n, dtype=bool), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    totals, lengths, nearest, at_target = None, np.zeros(n, dtype=int), np.full(n, np.inf), np.full(n, np.nan)
    present = np.zeros(n)
    while running.any():
        seen = obs if vec_normalize is None else vec_normalize.normalize_obs(obs)
        obs, reward, terminated, truncated, info = env.step(model.predict(seen, deterministic=deterministic)[0])
        ended = np.asarray(terminated) | np.asarray(truncated)
        step = _last_step_info(info, ended)  # the ended envs' rows from their final info
        found = reward_vector_value(step, reward_key)
        vector = np.asarray(reward if found is None else found, dtype=np.float32).astype(np.float64)
        vector = vector.reshape(n, -1) * running[:, None]
        totals = vector if totals is None else totals + vector
        if "collided" in step:
            collided |= running & np.asarray(step["collided"]).reshape(n, -1).any(axis=1)
        nearest = np.where(running, np.minimum(nearest, _closest_pairs(step, n)), nearest)
        alive = np.asarray(step["alive"]).reshape(n, -1).sum(axis=1) if "alive" in step else np.full(n, np.nan)
        present += np.where(running, alive, 0.0)
        lengths += running
        finishing = running & ended
        if "at_target" in step:
            at_target[finishing] = np.asarray(step["at_target"], dtype=np.float64).reshape(n, -1)[finishing].mean(axis=1)
        if "is_success" in step:
            success[finishing] = np.asarray(step["is_success"], dtype=bool)[finishing]
        running &= ~ended
    return _summary(totals, success, collided, at_target, lengths, nearest, present / np.maximum(lengths, 1))


def _last_step_info(info: dict[str, Any], ended: np.ndarray) -> dict[str, np.ndarray]:
    """A vector env's step info with the rows of the envs that ended taken from ``info["final_info"]``."""
    final = info.get("final_info")
    if final is None or not ended.any():
        return {key: value for key, value in info.items() if not key.startswith("_") and key != "final_info"}
    step = {}
    for key, value in final.items():
        if key.startswith("_") or key not in info:
            continue
        value, now = np.asarray(value), np.asarray(info[key])
        step[key] = np.where(ended.reshape(-1, *[1] * (now.ndim - 1)), value, now)
    return step


def _closest_pairs(step: dict[str, Any], n: int) -> np.ndarray:
    """Per env, the smallest distance between two alive drones of one step (inf without positions or pairs)."""
    if "positions" not in step:
        return np.full(n, np.inf)
    positions = np.asarray(step["positions"], dtype=np.float64)
    alive = np.asarray(step.get("alive", True), dtype=bool)
    alive = np.broadcast_to(alive.reshape(*alive.shape, *[1] * (2 - alive.ndim)), positions.shape[:2])
    rows, cols = np.triu_indices(positions.shape[1], k=1)
    gaps = np.linalg.norm(positions[:, rows] - positions[:, cols], axis=-1)
    gaps[~(alive[:, rows] & alive[:, cols])] = np.inf
    return gaps.min(axis=1, initial=np.inf)


def _closest_pair(info: dict[str, Any]) -> float:
    """The smallest distance between two alive drones of one step (inf without positions or with one drone)."""
    if "positions" not in info:
        return np.inf
    return float(_closest_pairs(dict(positions=[info["positions"]], alive=[info.get("alive", True)]), 1)[0])


def evaluation_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """
    ``env_kwargs`` with the env class's ``evaluation_kwargs`` (its training-only arguments, e.g. the navigation
    env's ``collision_mode`` and ``swap_probability``) set to their evaluation values.
    """

    try:
        entry_point = gym.spec(env_id).entry_point
    except gym.error.Error:  # an id not registered: building the env says so
        return dict(env_kwargs)
    env_class = gym.envs.registration.load_env_creator(entry_point) if isinstance(entry_point, str) else entry_point
    return {**env_kwargs, **getattr(env_class, "evaluation_kwargs", {})}
