"""Several reward sources seen as one Gymnasium env for one actor: N copies of an env (the paper's
environment duplication) and PettingZoo parallel envs. Observations are concatenated, the action is split,
each component's reward goes to the reward vector, and components that end early wait masked."""

import re
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class JointEnv(gym.Env):
    """
    Base of the joint envs: k components with Box observation and action spaces, one reward each.

    Subclasses call :meth:`_set_spaces` and implement ``reset`` and ``step`` with :meth:`_joint_observation`,
    :meth:`_split_action` and :meth:`_episode_end`. ``action_groups`` gives the action size of each component
    (pass it to :class:`~sb3_multicritic.MultiCriticPPO`, or rely on its equal split when the sizes are equal).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def _set_spaces(
        self, names: Sequence[str], observation_spaces: Sequence[gym.Space], action_spaces: Sequence[gym.Space]
    ) -> None:
        for name, kind, space in [(n, "observation", s) for n, s in zip(names, observation_spaces)] + [
            (n, "action", s) for n, s in zip(names, action_spaces)
        ]:
            if not isinstance(space, spaces.Box):
                raise TypeError(
                    f"{type(self).__name__} needs Box observation and action spaces: {name} has {kind} space {space} "
                    "(Discrete, MultiDiscrete, Dict and other spaces are not supported)"
                )
        self.component_names = list(names)
        self._observation_spaces, self._action_spaces = list(observation_spaces), list(action_spaces)
        self._obs_sizes = [int(np.prod(space.shape)) for space in observation_spaces]
        self.action_groups = [int(np.prod(space.shape)) for space in action_spaces]
        self._action_splits = np.cumsum(self.action_groups)[:-1]
        self.observation_space = spaces.Box(
            np.concatenate([np.asarray(s.low, dtype=np.float32).reshape(-1) for s in observation_spaces]),
            np.concatenate([np.asarray(s.high, dtype=np.float32).reshape(-1) for s in observation_spaces]),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(
            np.concatenate([np.asarray(s.low, dtype=np.float32).reshape(-1) for s in action_spaces]),
            np.concatenate([np.asarray(s.high, dtype=np.float32).reshape(-1) for s in action_spaces]),
            dtype=np.float32,
        )
        self.reward_space = spaces.Box(-np.inf, np.inf, (len(names),), dtype=np.float32)
        self.alive = np.ones(len(names), dtype=bool)
        self._ended_by_truncation = np.zeros(len(names), dtype=bool)

    def _joint_observation(self, observations: Sequence[np.ndarray | None]) -> np.ndarray:
        """Concatenate the components' observations; None (a component that ended) gives a zero slot."""
        parts = [
            np.zeros(size, dtype=np.float32) if obs is None else np.asarray(obs, dtype=np.float32).reshape(-1)
            for obs, size in zip(observations, self._obs_sizes)
        ]
        return np.concatenate(parts)

    def _split_action(self, action: np.ndarray) -> list[np.ndarray]:
        """The joint action cut into each component's slice, in its space's shape and dtype."""
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_space.shape}")
        return [
            part.reshape(space.shape).astype(space.dtype)
            for part, space in zip(np.split(action, self._action_splits), self._action_spaces)
        ]

    def _episode_end(self) -> tuple[bool, bool]:
        """(terminated, truncated) of the joint episode: over once every component has ended."""
        if self.alive.any():
            return False, False
        truncated = bool(self._ended_by_truncation.any())
        return not truncated, truncated

    def _info(self, rewards: np.ndarray, component_infos: Any) -> dict[str, Any]:
        """The joint info; ``component_infos`` (copied: envs may reuse their info dicts) keeps the components' own."""
        if isinstance(component_infos, dict):
            component_infos = {key: dict(value) for key, value in component_infos.items()}
        else:
            component_infos = [dict(info) for info in component_infos]
        return {"reward_vector": rewards.astype(np.float32), "alive": self.alive.copy(), "component_infos": component_infos}


class MultiTaskEnv(JointEnv):
    """
    N copies of a Gymnasium env with Box spaces as one env (the paper's environment duplication).

    Copy i gets slice i of the action and gives reward component i. A copy that ends before the others waits,
    masked (``info["alive"]``, zero observation slot, zero reward), until all have ended.

    :param env: an env id, a function that makes an env, or a list of envs (one per copy)
    :param n_copies: number of copies (for an id or a function)
    :param env_kwargs: keyword arguments of ``gym.make`` (for an id)
    """

    def __init__(self, env: str | Callable[[], gym.Env] | Sequence[gym.Env], n_copies: int | None = None, **env_kwargs: Any):
        if isinstance(env, (str, Callable)):  # type: ignore[arg-type]
            if not isinstance(n_copies, int) or n_copies < 1:
                raise ValueError(f"n_copies must be a positive integer, got {n_copies!r}")
            self.copies = [gym.make(env, **env_kwargs) if isinstance(env, str) else env() for _ in range(n_copies)]
        else:
            self.copies = list(env)
            if not self.copies:
                raise ValueError("MultiTaskEnv needs at least one env")
        names = [
            f"copy {i} ({copy.spec.id if copy.spec else type(copy.unwrapped).__name__})" for i, copy in enumerate(self.copies)
        ]
        self._set_spaces(names, [c.observation_space for c in self.copies], [c.action_space for c in self.copies])
        self._last_obs: list[np.ndarray | None] = [None] * len(self.copies)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        results = [copy.reset(seed=None if seed is None else seed + i, options=options) for i, copy in enumerate(self.copies)]
        self._last_obs = [obs for obs, _ in results]
        self.alive[:] = True
        self._ended_by_truncation[:] = False
        return self._joint_observation(self._last_obs), self._info(np.zeros(len(self.copies)), [info for _, info in results])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        rewards = np.zeros(len(self.copies))
        infos: list[dict[str, Any]] = [{} for _ in self.copies]
        for i, (copy, part) in enumerate(zip(self.copies, self._split_action(action))):
            if not self.alive[i]:
                continue
            obs, rewards[i], terminated, truncated, infos[i] = copy.step(part)
            self._last_obs[i] = obs
            if terminated or truncated:
                self.alive[i] = False
                self._ended_by_truncation[i] = truncated and not terminated
                self._last_obs[i] = None
        terminated, truncated = self._episode_end()
        return self._joint_observation(self._last_obs), float(rewards.sum()), terminated, truncated, self._info(rewards, infos)

    def close(self) -> None:
        for copy in self.copies:
            copy.close()


class PettingZooJointEnv(JointEnv):
    """
    A PettingZoo ``ParallelEnv`` with Box spaces as one Gymnasium env for a single actor.

    Observations are concatenated in the fixed order of ``possible_agents``; the joint action is split per
    agent; per-agent rewards are the reward vector. Agents that leave early are masked through
    ``info["alive"]`` with zero slots; the episode is over when every agent is done.

    :param env: the parallel env (e.g. ``mpe2.simple_spread_v4.parallel_env(continuous_actions=True)``)
    """

    def __init__(self, env: Any):
        self.env = env
        self.agents = list(env.possible_agents)
        self._set_spaces(
            [f"agent {agent!r}" for agent in self.agents],
            [env.observation_space(agent) for agent in self.agents],
            [env.action_space(agent) for agent in self.agents],
        )
        self.render_mode = getattr(env, "render_mode", None)

    def _observations(self, observations: dict[str, Any]) -> np.ndarray:
        return self._joint_observation(
            [observations.get(agent) if self.alive[i] else None for i, agent in enumerate(self.agents)]
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self.env.reset(seed=seed, options=options)
        self.alive = np.array([agent in observations for agent in self.agents])
        self._ended_by_truncation[:] = False
        return self._observations(observations), self._info(np.zeros(len(self.agents)), infos)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        parts = self._split_action(action)
        actions = {agent: part for agent, part, alive in zip(self.agents, parts, self.alive) if alive}
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        vector = np.array([float(rewards.get(agent, 0.0)) if self.alive[i] else 0.0 for i, agent in enumerate(self.agents)])
        for i, agent in enumerate(self.agents):
            if self.alive[i] and (
                terminations.get(agent, False) or truncations.get(agent, False) or agent not in observations
            ):
                self.alive[i] = False
                self._ended_by_truncation[i] = bool(truncations.get(agent, False)) and not terminations.get(agent, False)
        terminated, truncated = self._episode_end()
        return self._observations(observations), float(vector.sum()), terminated, truncated, self._info(vector, infos)

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra of sb3-multicritic that installs it."""


def require(module: str, extra: str) -> Any:
    """
    Import an optional dependency, or say which extra of sb3-multicritic installs it.

    :param module: the module to import
    :param extra: the name of the extra that provides it
    :raises MissingExtraError: naming the extra when the module is missing
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise MissingExtraError(
            f"{module} is not installed: install it with pip install 'sb3-multicritic[{extra}]'"
        ) from error


def newest_version(module: str) -> str:
    """
    The newest versioned module of an unversioned env name: ``"mpe2.simple_spread"`` -> ``"mpe2.simple_spread_v4"``
    when the installed release ships ``simple_spread_v3`` and ``simple_spread_v4``. A versioned name is returned as is,
    so that a user can pin one.

    :raises ImportError: when the package ships no version of the env
    """
    package, _, name = module.rpartition(".")
    if re.search(r"_v\d+$", name) or not package:
        return module
    import pkgutil

    found = {}
    for info in pkgutil.iter_modules(require(package, "pettingzoo").__path__):
        match = re.fullmatch(re.escape(name) + r"_v(\d+)", info.name)
        if match:
            found[int(match.group(1))] = f"{package}.{info.name}"
    if not found:
        raise ImportError(f"{package} ships no version of {name!r} (no module {name}_v<N> in {package})")
    return found[max(found)]


def make_pettingzoo_env(module: str, **env_kwargs: Any) -> PettingZooJointEnv:
    """
    ``PettingZooJointEnv(import_module(module).parallel_env(**env_kwargs))``, e.g.
    ``make_pettingzoo_env("mpe2.simple_spread", continuous_actions=True)``; an unversioned name takes the newest
    version the installed package ships (:func:`newest_version`).
    """
    require("pettingzoo", "pettingzoo")
    return PettingZooJointEnv(require(newest_version(module), "pettingzoo").parallel_env(**env_kwargs))


def make_mo_env(env_id: str, weights: Sequence[float] | None = None, **env_kwargs: Any) -> gym.Env:
    """An MO-Gymnasium env (``mo_gymnasium.make``) in :class:`~sb3_multicritic.common.wrappers.VectorRewardWrapper`."""
    from sb3_multicritic.common.wrappers import VectorRewardWrapper

    return VectorRewardWrapper(require("mo_gymnasium", "mo").make(env_id, **env_kwargs), weights=weights)
