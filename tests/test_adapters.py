"""Reward vectors from other ecosystems: MO-Gymnasium, PettingZoo, and duplicated Gymnasium tasks."""

import importlib
from typing import Any

import gymnasium as gym
import mo_gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from mo_gymnasium.wrappers import LinearReward
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import (
    MultiCriticPPO,
    MultiTaskEnv,
    PettingZooJointEnv,
    VectorRewardWrapper,
    make_mo_env,
    make_pettingzoo_env,
)
from sb3_multicritic.common.joint_envs import newest_version, require


class RecordingEnv(gym.Env):
    """A Box env that records its actions; rewards ``10 * index + step``; ends after ``length`` steps."""

    def __init__(self, index: int, action_dim: int, length: int, truncate: bool = False):
        self.index, self.length, self.truncate = index, length, truncate
        self.observation_space = spaces.Box(-100.0, 100.0, (2,), dtype=np.float32)
        self.action_space = spaces.Box(-10.0, 10.0, (action_dim,), dtype=np.float32)
        self.actions: list[np.ndarray] = []

    def _obs(self):
        return np.array([self.index, self.t], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {"index": self.index}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        done = self.t >= self.length
        return self._obs(), float(10 * self.index + self.t), done and not self.truncate, done and self.truncate, {}


class FakeParallelEnv:
    """A duck-typed PettingZoo ParallelEnv: agent "b" leaves after ``b_steps``; everyone truncates at 5 steps."""

    def __init__(self, action_space: gym.Space | None = None, observation_space: gym.Space | None = None, b_steps: int = 2):
        self.possible_agents = ["a", "b", "c"]
        self._action = action_space or spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._observation = observation_space or spaces.Box(-10.0, 10.0, (3,), dtype=np.float32)
        self.b_steps = b_steps
        self.received: list[dict[str, np.ndarray]] = []

    def observation_space(self, agent):
        return self._observation

    def action_space(self, agent):
        return self._action

    def _obs(self):
        return {agent: np.full(3, self.possible_agents.index(agent) + 1, dtype=np.float32) for agent in self.agents}

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return self._obs(), {agent: {} for agent in self.agents}

    def step(self, actions):
        self.received.append(actions)
        self.t += 1
        rewards = {agent: float(self.possible_agents.index(agent) + self.t) for agent in self.agents}
        terminations = {agent: agent == "b" and self.t >= self.b_steps for agent in self.agents}
        truncations = {agent: self.t >= 5 for agent in self.agents}
        infos = {agent: {} for agent in self.agents}
        self.agents = [agent for agent in self.agents if not (terminations[agent] or truncations[agent])]
        return self._obs(), rewards, terminations, truncations, infos


# ---------------------------------------------------------------------- training through each adapter


def test_trains_on_an_mo_gymnasium_env():
    env = make_vec_env(lambda: make_mo_env("mo-mountaincarcontinuous-v0"), n_envs=2, seed=0)
    check_env(make_mo_env("mo-mountaincarcontinuous-v0"), skip_render_check=True)
    # Objectives are not agents: the one action dimension serves both, so the ratio is the joint one.
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", ratio="joint", n_steps=64, batch_size=64, n_epochs=2)
    assert model.n_critics == 2
    model.learn(256)
    assert len(model.ep_vector_buffer) == 0 or model.ep_vector_buffer[0].shape == (2,)


def test_trains_on_a_pettingzoo_parallel_env():
    make = lambda: make_pettingzoo_env("mpe2.simple_spread", continuous_actions=True, N=3, max_cycles=25)  # noqa: E731
    check_env(make(), skip_render_check=True)
    model = MultiCriticPPO(
        "MlpPolicy", make_vec_env(make, n_envs=2, seed=0), critic="multi", n_steps=64, batch_size=64, n_epochs=2
    )
    assert model.n_critics == 3 and model.action_groups == [5, 5, 5]
    model.learn(256)
    assert model.ep_vector_buffer and model.ep_vector_buffer[0].shape == (3,)


def test_trains_on_duplicated_classic_control():
    make = lambda: MultiTaskEnv("Pendulum-v1", n_copies=3)  # noqa: E731
    check_env(make(), skip_render_check=True)
    model = MultiCriticPPO(
        "MlpPolicy", make_vec_env(make, n_envs=2, seed=0), critic="hybrid", n_steps=128, batch_size=64, n_epochs=2
    )
    model.learn(512)
    assert model.ep_vector_buffer and model.ep_vector_buffer[0].shape == (3,)


# ---------------------------------------------------------------------- the adapters are exact


def test_vector_reward_wrapper_is_exact():
    weights = np.array([0.25, 2.0])
    wrapped = VectorRewardWrapper(mo_gymnasium.make("mo-mountaincarcontinuous-v0"), weights=weights)
    reference = mo_gymnasium.make("mo-mountaincarcontinuous-v0")
    wrapped.reset(seed=3)
    reference.reset(seed=3)
    rng, total, done, steps = np.random.default_rng(0), np.zeros(2), False, 0
    while not done:
        steps += 1
        action = rng.uniform(-1, 1, (1,)).astype(np.float32)
        _, reward, terminated, truncated, info = wrapped.step(action)
        _, expected, *_ = reference.step(action)
        np.testing.assert_array_equal(info["reward_vector"], expected)
        assert reward == pytest.approx(float(weights @ expected))
        total += expected
        done = terminated or truncated
    np.testing.assert_allclose(info["episode_vector"]["r"], total, rtol=1e-6)
    assert info["episode_vector"]["l"] == steps


def test_vector_reward_wrapper_accepts_linear_reward():
    wrapped = VectorRewardWrapper(LinearReward(mo_gymnasium.make("mo-mountaincarcontinuous-v0"), weight=np.array([0.5, 0.5])))
    wrapped.reset(seed=0)
    _, reward, _, _, info = wrapped.step(np.zeros(1, dtype=np.float32))
    assert info["reward_vector"].shape == (2,) and reward == pytest.approx(float(info["reward_vector"].sum()))


def test_multi_task_env_routes_actions_and_masks_a_copy_that_ends_early():
    copies = [RecordingEnv(0, action_dim=2, length=2), RecordingEnv(1, action_dim=3, length=4, truncate=True)]
    env = MultiTaskEnv(copies)
    assert env.action_groups == [2, 3]
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, [0, 0, 1, 0])
    for step in range(1, 5):
        obs, reward, terminated, truncated, info = env.step(np.arange(5, dtype=np.float32) + 10 * step)
        expected_alive = [step < 2, step < 4]
        assert info["alive"].tolist() == expected_alive
        expected_rewards = [float(step) if step <= 2 else 0.0, 10.0 + step]
        np.testing.assert_array_equal(info["reward_vector"], expected_rewards)
        assert reward == sum(expected_rewards)
        if step >= 2:
            np.testing.assert_array_equal(obs[:2], 0.0)  # the ended copy's slot is zero
        assert (terminated, truncated) == (False, step == 4)  # one copy truncated: the joint episode is truncated
    assert [a.tolist() for a in copies[0].actions] == [[10, 11], [20, 21]]  # not stepped after its end
    assert [a.tolist() for a in copies[1].actions] == [[12, 13, 14], [22, 23, 24], [32, 33, 34], [42, 43, 44]]


def test_multi_task_env_equals_its_copies_step_by_step():
    env = MultiTaskEnv("Pendulum-v1", n_copies=2)
    references = [gym.make("Pendulum-v1") for _ in range(2)]
    obs, _ = env.reset(seed=7)
    expected_obs = [reference.reset(seed=7 + i)[0] for i, reference in enumerate(references)]
    np.testing.assert_array_equal(obs, np.concatenate(expected_obs))
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = rng.uniform(-2, 2, (2,)).astype(np.float32)
        obs, _, _, _, info = env.step(action)
        results = [reference.step(action[i : i + 1]) for i, reference in enumerate(references)]
        np.testing.assert_allclose(info["reward_vector"], [r[1] for r in results], rtol=1e-6)
        np.testing.assert_array_equal(obs, np.concatenate([r[0] for r in results]))


def test_pettingzoo_joint_env_routes_actions_and_masks_agents_that_leave():
    fake = FakeParallelEnv(b_steps=2)
    env = PettingZooJointEnv(fake)
    assert env.action_groups == [2, 2, 2] and env.observation_space.shape == (9,)
    env.reset(seed=0)
    for step in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(np.arange(6, dtype=np.float32) / 10 + step)
        b_alive = step < 2
        assert info["alive"].tolist() == ([True, b_alive, True] if step < 5 else [False, False, False])
        np.testing.assert_allclose(info["reward_vector"], [0 + step, (1 + step) if step <= 2 else 0.0, 2 + step])
        if not b_alive:
            np.testing.assert_array_equal(obs[3:6], 0.0)
    assert (terminated, truncated) == (False, True)
    assert set(fake.received[0]) == {"a", "b", "c"} and set(fake.received[2]) == {"a", "c"}  # b gets no action once gone
    np.testing.assert_allclose(fake.received[0]["b"], [1.2, 1.3])
    np.testing.assert_allclose(fake.received[0]["c"], [1.4, 1.5])


def test_pettingzoo_joint_env_equals_the_parallel_env_step_by_step():
    simple_spread = importlib.import_module(newest_version("mpe2.simple_spread"))
    env = PettingZooJointEnv(simple_spread.parallel_env(continuous_actions=True, N=3, max_cycles=10))
    reference = simple_spread.parallel_env(continuous_actions=True, N=3, max_cycles=10)
    obs, _ = env.reset(seed=4)
    expected, _ = reference.reset(seed=4)
    np.testing.assert_array_equal(obs, np.concatenate([expected[a] for a in reference.possible_agents]))
    rng = np.random.default_rng(0)
    for _ in range(10):
        action = rng.uniform(0, 1, (15,)).astype(np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        expected, rewards, *_ = reference.step({a: action[5 * i : 5 * i + 5] for i, a in enumerate(reference.possible_agents)})
        np.testing.assert_allclose(info["reward_vector"], [rewards[a] for a in reference.possible_agents], rtol=1e-6)
    assert truncated and not terminated


# ---------------------------------------------------------------------- bad input


def test_an_env_whose_reward_is_not_a_vector():
    with pytest.raises(ValueError, match="1-D reward_space .* declares reward_space=None"):
        VectorRewardWrapper(gym.make("Pendulum-v1"))

    class ScalarButDeclared(gym.Wrapper):
        reward_space = spaces.Box(-1, 1, (2,))

    wrapped = VectorRewardWrapper(ScalarButDeclared(gym.make("Pendulum-v1")))
    wrapped.reset(seed=0)
    with pytest.raises(ValueError, match=r"reward of shape \(\), expected a vector of shape \(2,\)"):
        wrapped.step(np.zeros(1, dtype=np.float32))


def test_pettingzoo_env_with_discrete_actions_or_spaces_that_do_not_fit():
    with pytest.raises(TypeError, match=r"agent 'a' has action space Discrete\(5\)"):
        PettingZooJointEnv(FakeParallelEnv(action_space=spaces.Discrete(5)))
    with pytest.raises(TypeError, match="agent 'agent_0' has action space Discrete"):
        make_pettingzoo_env("mpe2.simple_spread", continuous_actions=False)
    with pytest.raises(TypeError, match="agent 'a' has observation space Dict"):
        PettingZooJointEnv(FakeParallelEnv(observation_space=spaces.Dict(x=spaces.Box(0, 1, (1,)))))


def test_multi_task_env_of_unsupported_spaces():
    with pytest.raises(TypeError, match=r"copy 0 \(CartPole-v1\) has action space Discrete\(2\)"):
        MultiTaskEnv("CartPole-v1", n_copies=2)

    class DictObservation(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = spaces.Dict(state=env.observation_space)

        def observation(self, observation: Any):
            return {"state": observation}

    with pytest.raises(TypeError, match="has observation space Dict"):
        MultiTaskEnv(lambda: DictObservation(gym.make("Pendulum-v1")), n_copies=2)
    with pytest.raises(ValueError, match="n_copies must be a positive integer"):
        MultiTaskEnv("Pendulum-v1")


def test_a_missing_extra_is_named():
    with pytest.raises(ImportError, match=r"pip install 'sb3-multicritic\[mo\]'"):
        require("mo_gymnasium_that_does_not_exist", "mo")


def test_an_unversioned_env_name_takes_the_newest_version_installed():
    module = newest_version("mpe2.simple_spread")
    assert module.startswith("mpe2.simple_spread_v")
    assert newest_version("mpe2.simple_spread_v3") == "mpe2.simple_spread_v3"  # a pinned version is kept
    with pytest.raises(ImportError, match="ships no version of 'no_such_env'"):
        newest_version("mpe2.no_such_env")
