"""Bad input gets a clear error, before any training step, naming what was wrong and what was expected."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO


class RewardVectorEnv(gym.Wrapper):
    """Replaces info['reward_vector'] by ``make_vector(step)`` (None: removes it); hides reward_space."""

    reward_space = None

    def __init__(self, env, make_vector):
        super().__init__(env)
        self.make_vector = make_vector
        self.steps = 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        vector = self.make_vector(self.steps)
        info = {key: value for key, value in info.items() if key != "reward_vector"}
        if vector is not None:
            info["reward_vector"] = vector
        return obs, reward, terminated, truncated, info


def _model(make_vector, **kwargs):
    env = make_vec_env(lambda: RewardVectorEnv(MultiAgentGoalEnv(n_agents=2), make_vector), n_envs=1)
    return MultiCriticPPO("MlpPolicy", env, n_steps=16, batch_size=16, **kwargs)


def _fails_before_training(model, match):
    before = [p.detach().clone() for p in model.policy.parameters()]
    with pytest.raises(ValueError, match=match):
        model.learn(64)
    assert model._n_updates == 0
    assert all((a == b).all() for a, b in zip(before, model.policy.parameters()))


def test_missing_reward_vector():
    with pytest.raises(ValueError, match="reward_vector.*vector_reward"):
        _model(lambda step: None, critic="multi")
    model = _model(lambda step: None if step > 3 else np.zeros(2), critic="multi")
    _fails_before_training(model, r"returned no reward vector: expected info\['reward_vector'\]")


def test_reward_vector_whose_length_changes_or_differs_from_n_critics():
    model = _model(lambda step: np.zeros(2 if step < 5 else 3), critic="hybrid")
    _fails_before_training(model, r"shape \(3,\), expected \(2,\)")
    model = _model(lambda step: np.zeros(2), critic="multi", n_critics=2)
    model.learn(16)  # consistent
    with pytest.raises(ValueError, match=r"shape \(2,\), expected \(4,\)"):
        _model(lambda step: np.zeros(2), critic="multi", n_critics=4, action_groups=[1, 1, 1, 1]).learn(16)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_reward_vector(bad):
    model = _model(lambda step: np.array([0.0, bad if step == 3 else 0.0]), critic="multi")
    _fails_before_training(model, "NaN or inf")


def test_reward_vector_from_mo_gymnasium_key_is_accepted():
    class MOKey(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            info["vector_reward"] = info.pop("reward_vector")
            return obs, reward, terminated, truncated, info

    env = make_vec_env(lambda: MOKey(MultiAgentGoalEnv(n_agents=2)), n_envs=1)
    model = MultiCriticPPO("MlpPolicy", env, n_steps=16, batch_size=16)
    model.learn(32)
    assert len(model.ep_vector_buffer) == 1


def test_action_groups_that_do_not_sum_to_the_action_size():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, env_kwargs=dict(n_agents=2))
    with pytest.raises(ValueError, match=r"action_groups=\[1, 2\].*sum to the 4 action dimensions"):
        MultiCriticPPO("MlpPolicy", env, action_groups=[1, 2])
    with pytest.raises(ValueError, match=r"action_groups=\[4\] must give 2"):
        MultiCriticPPO("MlpPolicy", env, action_groups=[4])
    MultiCriticPPO("MlpPolicy", env, action_groups=[1, 3])  # unequal but valid


class TwoRewards(gym.Wrapper):
    """Declares two reward components on any env."""

    reward_space = spaces.Box(-np.inf, np.inf, (2,))


class ThreeActions(gym.ActionWrapper):
    """Pendulum with a 3-dimensional action (the torque is its first)."""

    action_space = spaces.Box(-2.0, 2.0, (3,), dtype=np.float32)

    def action(self, action):
        return action[:1]


def test_action_that_cannot_be_split_equally_or_bad_n_critics():
    env = make_vec_env(lambda: TwoRewards(gym.make("Pendulum-v1")), n_envs=1)
    with pytest.raises(
        ValueError, match=r"1 dimension\(s\) for 2 components, so the components share it .* needs ratio='joint'"
    ):
        MultiCriticPPO("MlpPolicy", env, critic="hybrid")
    three = make_vec_env(lambda: TwoRewards(ThreeActions(gym.make("Pendulum-v1"))), n_envs=1)
    with pytest.raises(ValueError, match="3 dimensions, which cannot be split equally among 2 components: pass action_groups"):
        MultiCriticPPO("MlpPolicy", three, critic="multi")
    MultiCriticPPO("MlpPolicy", env, critic="multi", ratio="joint")  # one joint ratio: nothing to split
    with pytest.raises(ValueError, match="n_critics must be a positive integer"):
        MultiCriticPPO("MlpPolicy", env, n_critics=0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(critic="dual"), r"Unknown critic 'dual': expected one of \('single', 'hybrid', 'multi', 'shared'\)"),
        (dict(ratio="per_step"), r"Unknown ratio 'per_step': expected one of \('joint', 'per_agent', 'per_dim'\)"),
    ],
)
def test_unknown_critic_or_ratio(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MultiCriticPPO("MlpPolicy", make_vec_env(MultiAgentGoalEnv, n_envs=1), **kwargs)


def test_plain_discrete_action_with_several_components():
    env = make_vec_env(lambda: TwoRewards(gym.make("CartPole-v1")), n_envs=1)
    with pytest.raises(ValueError, match="Discrete action space has one dimension and cannot be split among 2"):
        MultiCriticPPO("MlpPolicy", env, critic="multi")
    MultiCriticPPO("MlpPolicy", env, critic="multi", ratio="joint")  # nothing to split: allowed


def test_gsde_needs_a_box_action_space():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, env_kwargs=dict(n_agents=2, action_type="multi_discrete"))
    with pytest.raises(ValueError, match=r"gSDE\) can only be used with continuous actions"):
        MultiCriticPPO("MlpPolicy", env, use_sde=True)


def test_wrong_rollout_buffer_class():
    from stable_baselines3.common.buffers import RolloutBuffer

    with pytest.raises(TypeError, match="MultiCriticRolloutBuffer subclass"):
        MultiCriticPPO("MlpPolicy", make_vec_env(MultiAgentGoalEnv, n_envs=1), rollout_buffer_class=RolloutBuffer)


def test_wrong_alive_mask():
    class BadAlive(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            info["alive"] = [True]
            return obs, reward, terminated, truncated, info

    env = make_vec_env(lambda: BadAlive(MultiAgentGoalEnv(n_agents=2)), n_envs=1)
    model = MultiCriticPPO("MlpPolicy", env, n_steps=16, batch_size=16)
    _fails_before_training(model, r"info\['alive'\] has shape \(1,\), expected \(2,\)")
