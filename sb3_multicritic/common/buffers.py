"""Rollout buffers with a reward-component axis: per-component rewards, values, GAE and alive masks."""

from collections.abc import Generator

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_multicritic.common.type_aliases import (
    MultiCriticDictRolloutBufferSamples,
    MultiCriticRolloutBufferSamples,
)


class MultiCriticRolloutBuffer(RolloutBuffer):
    """
    Rollout buffer of :class:`~sb3_multicritic.MultiCriticPPO`.

    Like SB3's ``RolloutBuffer``, with a trailing axis of size ``n_values`` (the values per state: one per reward
    component, or 1 for ``critic="single"``) on rewards, values, returns, advantages and dones, of size ``n_critics``
    (the reward components) on the alive masks, and ``n_log_probs`` log-probabilities per step (1 for the
    joint ratio, one per agent or one per action dimension). GAE runs per component, each with its own
    ``done`` (the episode's end or the end of that component's agent):

    .. math::
        \\delta^i_t = r^i_t + \\gamma V^i(s_{t+1})(1 - d^i_t) - V^i(s_t), \\quad
        A^i_t = \\delta^i_t + \\gamma\\lambda(1 - d^i_t) A^i_{t+1}, \\quad G^i_t = A^i_t + V^i(s_t)

    :param buffer_size: number of steps per env
    :param observation_space: observation space
    :param action_space: action space
    :param device: PyTorch device
    :param gae_lambda: GAE lambda (1.0: Monte-Carlo returns with bootstrap)
    :param gamma: discount factor
    :param n_envs: number of parallel envs
    :param n_values: number of values per state
    :param n_critics: number of reward components, the alive masks' columns (``n_values`` by default)
    :param n_log_probs: number of log-probabilities stored per step
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
        n_values: int = 1,
        n_critics: int | None = None,
        n_log_probs: int = 1,
    ):
        self.n_values = n_values
        self.n_critics = n_values if n_critics is None else n_critics
        self.n_log_probs = n_log_probs
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)

    def _reset_observations(self) -> None:
        self.observations = np.zeros((self.buffer_size, self.n_envs, *self.obs_shape), dtype=self.observation_space.dtype)

    def reset(self) -> None:
        self._reset_observations()
        shape, per_component = (self.buffer_size, self.n_envs), (self.buffer_size, self.n_envs, self.n_values)
        self.actions = np.zeros((*shape, self.action_dim), dtype=self.action_space.dtype)
        self.rewards = np.zeros(per_component, dtype=np.float32)
        self.returns = np.zeros(per_component, dtype=np.float32)
        self.values = np.zeros(per_component, dtype=np.float32)
        self.advantages = np.zeros(per_component, dtype=np.float32)
        self.dones = np.zeros(per_component, dtype=np.float32)
        self.alive = np.ones((*shape, self.n_critics), dtype=np.float32)
        self.episode_starts = np.zeros(shape, dtype=np.float32)
        self.log_probs = np.zeros((*shape, self.n_log_probs), dtype=np.float32)
        self.generator_ready = False
        self.pos, self.full = 0, False

    def _add_observations(self, obs: np.ndarray) -> None:
        if isinstance(self.observation_space, spaces.Discrete):
            obs = obs.reshape((self.n_envs, *self.obs_shape))
        self.observations[self.pos] = np.array(obs)

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray | dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor,
        log_prob: th.Tensor,
        dones: np.ndarray,
        alive: np.ndarray | None = None,
    ) -> None:
        """
        :param obs: observations s_t
        :param action: actions a_t
        :param reward: rewards r_t, shape (n_envs, n_values)
        :param episode_start: whether s_t starts an episode, shape (n_envs,)
        :param value: V(s_t), shape (n_envs, n_values)
        :param log_prob: log-probabilities of a_t, shape (n_envs, n_log_probs)
        :param dones: per-component end after this step (episode end or the agent's own end), (n_envs, n_values)
        :param alive: whether each component's agent acted at s_t, (n_envs, n_critics); None: all alive
        """
        self._add_observations(obs)  # type: ignore[arg-type]
        self.actions[self.pos] = np.array(action).reshape((self.n_envs, self.action_dim))
        self.rewards[self.pos] = np.asarray(reward).reshape(self.n_envs, self.n_values)
        self.episode_starts[self.pos] = np.array(episode_start)
        self.values[self.pos] = value.detach().cpu().numpy().reshape(self.n_envs, self.n_values)
        self.log_probs[self.pos] = log_prob.detach().cpu().numpy().reshape(self.n_envs, self.n_log_probs)
        self.dones[self.pos] = np.asarray(dones).reshape(self.n_envs, self.n_values)
        self.alive[self.pos] = 1.0 if alive is None else np.asarray(alive).reshape(self.n_envs, self.n_critics)
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray | None = None) -> None:  # type: ignore[override]
        """
        Per-component GAE(lambda) advantages and TD(lambda) returns.

        :param last_values: V(s_T) of the observation after the last step, shape (n_envs, n_values)
        :param dones: unused, the per-component dones given to :meth:`add` are used (SB3 signature)
        """
        next_values = last_values.detach().cpu().numpy().reshape(self.n_envs, self.n_values)
        last_gae_lam = 0
        for step in reversed(range(self.buffer_size)):
            next_non_terminal = 1.0 - self.dones[step]
            delta = self.rewards[step] + self.gamma * next_values * next_non_terminal - self.values[step]
            last_gae_lam = delta + self.gamma * self.gae_lambda * next_non_terminal * last_gae_lam
            self.advantages[step] = last_gae_lam
            next_values = self.values[step]
        self.returns = self.advantages + self.values

    @property
    def all_alive(self) -> bool:
        """Whether every component's agent acted at every stored step (no masking needed)."""
        return bool(self.alive.min() == 1.0)

    def _flatten_observations(self) -> None:
        self.observations = self.swap_and_flatten(self.observations)

    _flat_names = ("actions", "values", "log_probs", "advantages", "returns", "alive")

    def get(self, batch_size: int | None = None) -> Generator[MultiCriticRolloutBufferSamples, None, None]:  # type: ignore[override]
        assert self.full, "the rollout buffer is not full yet"
        indices = np.random.permutation(self.buffer_size * self.n_envs)
        if not self.generator_ready:
            self._flatten_observations()
            for name in self._flat_names:
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self.generator_ready = True
        if batch_size is None:
            batch_size = self.buffer_size * self.n_envs
        start_idx = 0
        while start_idx < self.buffer_size * self.n_envs:
            yield self._get_samples(indices[start_idx : start_idx + batch_size])
            start_idx += batch_size

    def _sample_observations(self, batch_inds: np.ndarray) -> th.Tensor | dict[str, th.Tensor]:
        return self.to_torch(self.observations[batch_inds])

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> MultiCriticRolloutBufferSamples:  # type: ignore[override]
        return self._samples_class(
            self._sample_observations(batch_inds),
            self.to_torch(self.actions[batch_inds].astype(np.float32, copy=False)),
            *(
                self.to_torch(self.__dict__[name][batch_inds])
                for name in ("values", "log_probs", "advantages", "returns", "alive")
            ),
        )

    _samples_class = MultiCriticRolloutBufferSamples


class MultiCriticDictRolloutBuffer(MultiCriticRolloutBuffer):
    """:class:`MultiCriticRolloutBuffer` for Dict observation spaces."""

    observation_space: spaces.Dict
    _samples_class = MultiCriticDictRolloutBufferSamples  # type: ignore[assignment]

    def __init__(self, buffer_size: int, observation_space: spaces.Dict, *args, **kwargs):
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(f"MultiCriticDictRolloutBuffer needs a Dict observation space, got {observation_space}")
        super().__init__(buffer_size, observation_space, *args, **kwargs)

    def _reset_observations(self) -> None:
        self.observations = {  # type: ignore[assignment]
            key: np.zeros((self.buffer_size, self.n_envs, *shape), dtype=self.observation_space[key].dtype)
            for key, shape in self.obs_shape.items()  # type: ignore[union-attr]
        }

    def _add_observations(self, obs: dict[str, np.ndarray]) -> None:  # type: ignore[override]
        for key in self.observations.keys():  # type: ignore[union-attr]
            obs_ = np.array(obs[key])
            if isinstance(self.observation_space.spaces[key], spaces.Discrete):
                obs_ = obs_.reshape((self.n_envs, *self.obs_shape[key]))  # type: ignore[index]
            self.observations[key][self.pos] = obs_  # type: ignore[index]

    def _flatten_observations(self) -> None:
        self.observations = {key: self.swap_and_flatten(obs) for key, obs in self.observations.items()}  # type: ignore[union-attr]

    def _sample_observations(self, batch_inds: np.ndarray) -> dict[str, th.Tensor]:
        return {key: self.to_torch(obs[batch_inds]) for key, obs in self.observations.items()}  # type: ignore[union-attr]
