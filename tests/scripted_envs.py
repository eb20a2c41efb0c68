"""Deterministic envs with a known schedule of rewards, deaths and episode ends, for exact tests."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ScriptedEnv(gym.Env):
    """
    Two agents, one action dimension each. Episodes alternate between two scripts:

    - even episodes last 4 steps and are truncated (time limit); agent 1 dies during step 1;
    - odd episodes last 2 steps and terminate.

    The reward of agent i at step t of an episode is ``(i + 1) + 0.1 * t`` while it is alive, 0 after.
    The observation is the number of steps taken since construction, over 10.
    Every action is recorded in ``actions``.
    """

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 1e3, (1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.reward_space = spaces.Box(-np.inf, np.inf, (2,), dtype=np.float32)
        self.episode = -1
        self.total_steps = 0
        self.actions: list[np.ndarray] = []

    def _obs(self) -> np.ndarray:
        return np.array([self.total_steps / 10.0], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        self.alive = np.ones(2, dtype=bool)
        return self._obs(), {"alive": self.alive.copy()}

    def step(self, action):
        self.actions.append(np.array(action))
        rewards = np.where(self.alive, np.arange(1, 3) + 0.1 * self.t, 0.0)
        even = self.episode % 2 == 0
        if even and self.t == 1:
            self.alive[1] = False
        self.t += 1
        self.total_steps += 1
        truncated = even and self.t == 4
        terminated = (not even) and self.t == 2
        info = {"reward_vector": rewards.astype(np.float32), "alive": self.alive.copy()}
        return self._obs(), float(rewards.sum()), terminated, truncated, info
