"""The toy k-agent env follows Gymnasium's API."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sb3_multicritic  # noqa: F401  (registers the id)
from sb3_multicritic import MultiAgentGoalEnv


@pytest.mark.parametrize("action_type", ["box", "multi_discrete", "multi_binary"])
@pytest.mark.parametrize("n_agents", [1, 3])
def test_check_env(action_type, n_agents):
    check_env(MultiAgentGoalEnv(n_agents=n_agents, action_type=action_type), skip_render_check=True)


def test_registered_id_and_reward_convention():
    env = gym.make("sb3_multicritic/MultiAgentGoal-v0", n_agents=3, reward_scales=[10.0, 1.0, 1.0])
    env.reset(seed=0)
    _, reward, _, _, info = env.step(env.action_space.sample())
    assert env.unwrapped.reward_space.shape == (3,)
    assert reward == pytest.approx(float(info["reward_vector"].sum()), rel=1e-6)
    distances = info["distance"]
    np.testing.assert_allclose(info["reward_vector"], -np.array([10.0, 1.0, 1.0]) * distances, rtol=1e-6)


def test_moving_towards_the_goal_reaches_it():
    env = MultiAgentGoalEnv(n_agents=2, remove_on_goal=True)
    obs, _ = env.reset(seed=3)
    for _ in range(env.max_episode_steps):
        to_goal = obs.reshape(2, 4)[:, 2:]
        action = np.clip(to_goal / env.step_size, -1, 1).reshape(-1)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break
    assert terminated and not info["alive"].any() and np.all(obs == 0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(n_agents=0), "n_agents must be a positive integer"),
        (dict(action_type="joystick"), "Unknown action_type 'joystick'"),
        (dict(n_agents=2, action_type="discrete"), "moves one agent"),
        (dict(n_agents=2, reward_scales=[1.0]), "reward_scales must be 2 positive numbers"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MultiAgentGoalEnv(**kwargs)
