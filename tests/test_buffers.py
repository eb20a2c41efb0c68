"""Per-component GAE against a hand computation, through collect_rollouts (bootstrap, own ends, masks)."""

import numpy as np
import pytest
import torch as th
from scripted_envs import ScriptedEnv
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.common.buffers import MultiCriticRolloutBuffer

GAMMA, LAM = 0.9, 0.8


def _collect(critic: str, n_steps: int = 6):
    model = MultiCriticPPO(
        "MlpPolicy",
        DummyVecEnv([ScriptedEnv]),
        critic=critic,
        n_steps=n_steps,
        batch_size=n_steps,
        gamma=GAMMA,
        gae_lambda=LAM,
        seed=0,
    )
    _, callback = model._setup_learn(n_steps, None)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_steps)
    return model


def _value(model, obs_value: float) -> np.ndarray:
    with th.no_grad():
        return model.policy.predict_values(th.tensor([[obs_value]], dtype=th.float32))[0].numpy().astype(np.float64)


@pytest.mark.parametrize("critic", ["hybrid", "multi"])
def test_per_component_gae_matches_hand_computation(critic):
    model = _collect(critic)
    buffer = model.rollout_buffer
    values = buffer.values[:, 0].astype(np.float64)  # V^i(s_t), s_t = t / 10
    for t in range(6):
        np.testing.assert_allclose(values[t], _value(model, t / 10.0), rtol=1e-6)

    # The script, written out: rewards, alive masks, episode ends, truncations.
    raw = np.array([[1.0, 2.0], [1.1, 2.1], [1.2, 0.0], [1.3, 0.0], [1.0, 2.0], [1.1, 2.1]])
    alive = np.array([[1, 1], [1, 1], [1, 0], [1, 0], [1, 1], [1, 1]], dtype=bool)
    own_end = np.zeros((6, 2), dtype=bool)
    own_end[1, 1] = True  # agent 1 dies during step 1
    episode_end = np.array([0, 0, 0, 1, 0, 1], dtype=bool)  # step 3 truncated, step 5 terminated
    v_terminal = _value(model, 0.4)  # the terminal observation of the truncated episode
    v_last = _value(model, 0.6)

    np.testing.assert_array_equal(buffer.alive[:, 0].astype(bool), alive)
    np.testing.assert_allclose(buffer.rewards[3, 0], raw[3] + GAMMA * v_terminal, rtol=1e-6)

    expected = np.zeros((6, 2))
    for i in range(2):
        advantage = 0.0
        for t in reversed(range(6)):
            reward = raw[t, i] + (GAMMA * v_terminal[i] if t == 3 else 0.0)
            done = episode_end[t] or own_end[t, i]
            next_value = v_last[i] if t == 5 else values[t + 1, i]
            delta = reward + GAMMA * next_value * (1 - done) - values[t, i]
            advantage = delta + GAMMA * LAM * (1 - done) * advantage
            expected[t, i] = advantage
    np.testing.assert_allclose(buffer.advantages[:, 0], expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffer.returns[:, 0], expected + values, rtol=1e-5, atol=1e-6)

    # A few entries in closed form.
    # Agent 1's own end is a terminal for its critic: A^1_1 = r^1_1 - V^1(s_1).
    assert buffer.advantages[1, 0, 1] == pytest.approx(2.1 - values[1, 1], rel=1e-5)
    # The truncated step bootstraps the terminal observation: A^0_3 = r + gamma V(s_term) - V(s_3).
    assert buffer.advantages[3, 0, 0] == pytest.approx(1.3 + GAMMA * v_terminal[0] - values[3, 0], rel=1e-5)
    # The terminated last step does not bootstrap: A_5 = r_5 - V(s_5).
    np.testing.assert_allclose(buffer.advantages[5, 0], raw[5] - values[5], rtol=1e-5)
    # Agent 0 lives through step 1: its advantage there chains to step 2.
    delta_1 = 1.1 + GAMMA * values[2, 0] - values[1, 0]
    assert buffer.advantages[1, 0, 0] == pytest.approx(delta_1 + GAMMA * LAM * buffer.advantages[2, 0, 0], rel=1e-5)


def test_single_critic_uses_summed_scalar_reward():
    model = _collect("single")
    buffer = model.rollout_buffer
    assert buffer.rewards.shape == (6, 1, 1)
    np.testing.assert_allclose(buffer.rewards[[0, 1, 2, 4, 5], 0, 0], [3.0, 3.2, 1.2, 3.0, 3.2], rtol=1e-6)


def test_buffer_gae_with_lambda_one_is_discounted_return():
    """With gae_lambda=1 and V=0 the return is the plain discounted sum the paper writes."""
    space = ScriptedEnv().observation_space
    buffer = MultiCriticRolloutBuffer(
        4, space, ScriptedEnv().action_space, device="cpu", gae_lambda=1.0, gamma=0.5, n_values=2
    )
    rewards = np.array([[1.0, 0.0], [2.0, 1.0], [4.0, 1.0], [8.0, 1.0]])
    for t in range(4):
        dones = np.array([[t == 3, t == 1]])
        buffer.add(
            np.zeros((1, 1)), np.zeros((1, 2)), rewards[t][None], np.array([t == 0]), th.zeros(1, 2), th.zeros(1, 1), dones
        )
    buffer.compute_returns_and_advantage(th.zeros(1, 2))
    np.testing.assert_allclose(buffer.returns[:, 0, 0], [1 + 1 + 1 + 1, 2 + 2 + 2, 4 + 4, 8])
    np.testing.assert_allclose(buffer.returns[:, 0, 1], [0 + 0.5, 1, 1 + 0.5, 1])
