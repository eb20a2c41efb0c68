"""A tiny k-agent environment without physics engine, for tests, docs and the toy configs."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ACTION_TYPES = ("box", "multi_discrete", "multi_binary", "discrete")

# Unit moves of the discrete action types: stay, +x, -x, +y, -y.
_MOVES = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64)


class MultiAgentGoalEnv(gym.Env):
    """
    ## Description
    ``n_agents`` point agents on the plane square [-1, 1]^2, each with its own goal drawn per episode.
    One joint action moves all of them; each agent's reward is its own. The imbalance the paper is about
    is set with ``reward_scales`` (e.g. ``[10, 1]``: agent 0's reward dominates the sum).

    ## Action Space
    Per agent, concatenated in agent order: ``"box"``: a velocity in [-1, 1]^2 (``Box(-1, 1, (2 n,))``);
    ``"multi_discrete"``: a sub-action in {-1, 0, +1} per axis (``MultiDiscrete([3] * 2 n)``);
    ``"multi_binary"``: four bits +x, -x, +y, -y (``MultiBinary(4 n)``); ``"discrete"`` (one agent only):
    stay, +x, -x, +y, -y. An agent moves by ``step_size`` times its velocity each step.

    ## Observation Space
    ``Box(float32, (4 n,))``: per agent its position (in [-1, 1]) and the vector to its goal (in [-2, 2]).
    Slots of removed agents are zero.

    ## Rewards
    Agent i gets ``-reward_scales[i] * distance_i`` after each step (0 once removed). The scalar reward is
    the sum; the vector is in ``info["reward_vector"]`` and declared by ``reward_space``.

    ## Episode End
    Truncated after ``max_episode_steps``. With ``remove_on_goal=True`` an agent that comes within
    ``goal_radius`` of its goal is removed (``info["alive"]`` turns False) and the episode terminates once
    all are removed.

    ## Arguments
    ``n_agents`` (>= 1), ``action_type`` (see above), ``max_episode_steps``, ``step_size``, ``goal_radius``,
    ``reward_scales`` (one positive factor per agent), ``remove_on_goal``.

    ## Version History
    * v0: initial version
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        n_agents: int = 2,
        action_type: str = "box",
        max_episode_steps: int = 32,
        step_size: float = 0.15,
        goal_radius: float = 0.1,
        reward_scales: list[float] | None = None,
        remove_on_goal: bool = False,
    ):
        if not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
            raise ValueError(f"n_agents must be a positive integer, got {n_agents!r}")
        if action_type not in ACTION_TYPES:
            raise ValueError(f"Unknown action_type {action_type!r}: expected one of {ACTION_TYPES}")
        if action_type == "discrete" and n_agents != 1:
            raise ValueError(f"action_type='discrete' moves one agent, got n_agents={n_agents}")
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        scales = np.ones(n_agents) if reward_scales is None else np.asarray(reward_scales, dtype=np.float64)
        if scales.shape != (n_agents,) or np.any(scales <= 0):
            raise ValueError(f"reward_scales must be {n_agents} positive numbers, got {reward_scales!r}")
        self.n_agents = int(n_agents)
        self.action_type = action_type
        self.max_episode_steps = int(max_episode_steps)
        self.step_size = float(step_size)
        self.goal_radius = float(goal_radius)
        self.reward_scales = scales
        self.remove_on_goal = bool(remove_on_goal)

        n = self.n_agents
        self.action_space = {
            "box": spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32),
            "multi_discrete": spaces.MultiDiscrete([3] * (2 * n)),
            "multi_binary": spaces.MultiBinary(4 * n),
            "discrete": spaces.Discrete(5),
        }[action_type]
        high = np.tile(np.array([1.0, 1.0, 2.0, 2.0], dtype=np.float32), n)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.reward_space = spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)
        self._positions = np.zeros((n, 2))
        self._goals = np.zeros((n, 2))
        self._alive = np.ones(n, dtype=bool)
        self._steps = 0

    def _velocities(self, action: np.ndarray) -> np.ndarray:
        action = np.asarray(action)
        if self.action_type == "box":
            return np.clip(action.astype(np.float64), -1.0, 1.0).reshape(self.n_agents, 2)
        if self.action_type == "multi_discrete":
            return action.astype(np.float64).reshape(self.n_agents, 2) - 1.0
        if self.action_type == "multi_binary":
            bits = action.astype(np.float64).reshape(self.n_agents, 4)
            return np.stack([bits[:, 0] - bits[:, 1], bits[:, 2] - bits[:, 3]], axis=1)
        return _MOVES[int(action)][None, :]

    def _obs(self) -> np.ndarray:
        obs = np.concatenate([self._positions, self._goals - self._positions], axis=1)
        obs[~self._alive] = 0.0
        return obs.astype(np.float32).reshape(-1)

    def _info(self, rewards: np.ndarray, distances: np.ndarray) -> dict[str, Any]:
        return {
            "reward_vector": rewards.astype(np.float32),
            "alive": self._alive.copy(),
            "distance": distances,
            "at_goal": distances < self.goal_radius,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._positions = self.np_random.uniform(-1.0, 1.0, (self.n_agents, 2))
        self._goals = self.np_random.uniform(-1.0, 1.0, (self.n_agents, 2))
        self._alive[:] = True
        self._steps = 0
        distances = np.linalg.norm(self._goals - self._positions, axis=1)
        return self._obs(), self._info(np.zeros(self.n_agents), distances)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        velocities = self._velocities(action)
        if not np.all(np.isfinite(velocities)):
            raise ValueError(f"action contains NaN or inf: {action!r}")
        moving = self._alive[:, None]
        self._positions = np.where(moving, np.clip(self._positions + self.step_size * velocities, -1.0, 1.0), self._positions)
        self._steps += 1
        distances = np.linalg.norm(self._goals - self._positions, axis=1)
        rewards = np.where(self._alive, -self.reward_scales * distances, 0.0)
        if self.remove_on_goal:
            self._alive &= distances >= self.goal_radius
        terminated = bool(self.remove_on_goal and not self._alive.any())
        truncated = self._steps >= self.max_episode_steps
        return self._obs(), float(rewards.sum()), terminated, truncated, self._info(rewards, distances)
