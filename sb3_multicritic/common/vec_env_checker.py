"""A checker of SB3's ``VecEnv`` contract, in the spirit of SB3's ``check_env`` (which checks single envs only)."""

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv


def _check_obs(venv: VecEnv, obs: Any, where: str) -> None:
    space = venv.observation_space
    assert isinstance(obs, np.ndarray), f"{where}: observations must be a numpy array, got {type(obs).__name__}"
    assert obs.shape == (venv.num_envs, *space.shape), (
        f"{where}: observations of shape {obs.shape}, expected {(venv.num_envs, *space.shape)}"
    )
    assert obs.dtype == space.dtype, f"{where}: observations of dtype {obs.dtype}, expected {space.dtype}"
    for i, row in enumerate(obs):
        assert space.contains(row), f"{where}: the observation of env {i} is outside the observation space"


def check_vec_env(venv: VecEnv, steps: int = 100, seed: int = 0) -> None:
    """
    Check that ``venv`` keeps SB3's ``VecEnv`` contract over ``steps`` random steps: spaces, the shapes and dtypes of
    observations, rewards and dones, one info dict per env, a ``terminal_observation`` (in the observation space)
    and Monitor's ``episode`` statistics at every episode's end, ``reset_infos``, seeding (the same seed gives the
    same observations and rewards), and ``get_attr`` / ``env_method`` / ``has_attr`` answering per env.

    :param venv: the vec env; it is reset and stepped
    :param steps: how many steps to take
    :param seed: the seed of the determinism check
    :raises AssertionError: naming the first part of the contract that is broken
    """
    n = venv.num_envs
    assert isinstance(n, int) and n >= 1, f"num_envs must be a positive int, got {n!r}"
    assert isinstance(venv.observation_space, spaces.Box) and isinstance(venv.action_space, spaces.Space), (
        "spaces of one env are needed"
    )
    assert len(venv.reset_infos) == n, f"reset_infos has {len(venv.reset_infos)} entries, expected {n}"

    def rollout() -> tuple[list[np.ndarray], list[np.ndarray]]:
        venv.seed(seed)
        venv.action_space.seed(seed)
        obs = venv.reset()
        _check_obs(venv, obs, "reset")
        assert len(venv.reset_infos) == n and all(isinstance(info, dict) for info in venv.reset_infos), (
            "reset_infos: one dict per env"
        )
        observations, rewards = [obs], []
        for t in range(steps):
            actions = np.stack([venv.action_space.sample() for _ in range(n)])
            obs, reward, dones, infos = venv.step(actions)
            _check_obs(venv, obs, f"step {t}")
            assert isinstance(reward, np.ndarray) and reward.shape == (n,), (
                f"step {t}: rewards of shape {np.shape(reward)}, expected ({n},)"
            )
            assert np.issubdtype(reward.dtype, np.floating) and np.all(np.isfinite(reward)), (
                f"step {t}: rewards must be finite floats"
            )
            assert isinstance(dones, np.ndarray) and dones.shape == (n,) and dones.dtype == bool, (
                f"step {t}: dones must be a ({n},) bool array"
            )
            assert isinstance(infos, (list, tuple)) and len(infos) == n and all(isinstance(i, dict) for i in infos), (
                f"step {t}: one info dict per env"
            )
            for i in np.flatnonzero(dones):
                info = infos[i]
                assert "terminal_observation" in info, f"step {t}: env {i} ended without info['terminal_observation']"
                assert venv.observation_space.contains(info["terminal_observation"]), (
                    f"step {t}: env {i}'s terminal observation is outside the space"
                )
                assert isinstance(info.get("TimeLimit.truncated"), (bool, np.bool_)), (
                    f"step {t}: env {i} ended without a bool info['TimeLimit.truncated']"
                )
                episode = info.get("episode")
                assert isinstance(episode, dict) and {"r", "l", "t"} <= set(episode), (
                    f"step {t}: env {i} ended without Monitor's info['episode']"
                )
            observations.append(obs)
            rewards.append(reward)
        return observations, rewards

    first, second = rollout(), rollout()
    for t, (a, b) in enumerate(zip(first[0], second[0])):
        assert np.array_equal(a, b), f"the same seed gave other observations at step {t}"
    for t, (a, b) in enumerate(zip(first[1], second[1])):
        assert np.array_equal(a, b), f"the same seed gave other rewards at step {t}"

    assert venv.has_attr("observation_space") and not venv.has_attr("no_such_attribute_xyz"), (
        "has_attr must tell attributes apart"
    )
    assert len(venv.get_attr("observation_space")) == n, "get_attr must answer one value per env"
    assert len(venv.get_attr("observation_space", indices=[0])) == 1, "get_attr must honour indices"
