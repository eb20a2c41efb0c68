"""Per-component alive masks: dead agents are left out of the policy loss and of their critic's loss."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from test_policies import member_grad_norms

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO


class SecondAgentDead(gym.Wrapper):
    """Agent 1 of the toy env is absent for whole episodes (``report=False``: nobody says so)."""

    def __init__(self, env, report: bool = True):
        super().__init__(env)
        self.report = report

    def _mark(self, info):
        info["reward_vector"] = info["reward_vector"] * np.array([1.0, 0.0], dtype=np.float32)
        if self.report:
            info["alive"] = np.array([True, False])
        return info

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, self._mark(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._mark(info)


def _gradients(ratio: str, report: bool):
    env = make_vec_env(lambda: SecondAgentDead(MultiAgentGoalEnv(n_agents=2), report), n_envs=2, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", ratio=ratio, n_steps=32, batch_size=64, seed=0)
    model.learn(64)  # one rollout + one update, so that ratios differ from 1 in the next rollout
    _, callback = model._setup_learn(64, None, reset_num_timesteps=False)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, 32)
    batch = next(model.rollout_buffer.get(64))
    model.policy.optimizer.zero_grad()
    loss, parts = model._losses(batch, 0.2, None, use_masks=not model.rollout_buffer.all_alive)
    loss.backward()
    return model, batch, parts


@pytest.mark.parametrize("ratio", ["joint", "per_agent", "per_dim"])
def test_dead_agent_dims_and_critic_get_no_gradient(ratio):
    model, batch, parts = _gradients(ratio, report=True)
    assert (batch.alive[:, 1] == 0).all() and (batch.alive[:, 0] == 1).all()
    action_grad = model.policy.action_net.weight.grad
    assert action_grad[:2].abs().sum() > 0, "the living agent's dims must be trained"
    assert action_grad[2:].abs().sum() == 0, "the dead agent's dims must not be trained"
    assert all(norm > 0 for norm in member_grad_norms(model.policy.value_net, 0))
    assert all(norm == 0 for norm in member_grad_norms(model.policy.value_net, 1))
    assert parts["critic_losses"][1] == 0


def test_without_alive_mask_the_dead_dims_are_trained():
    """The control of the test above: the same setup without info['alive'] trains agent 1's dims."""
    model, batch, _ = _gradients("per_dim", report=False)
    assert (batch.alive == 1).all()
    assert model.policy.action_net.weight.grad[2:].abs().sum() > 0


def test_removed_agents_are_masked_from_their_end():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0, env_kwargs=dict(n_agents=2, remove_on_goal=True, goal_radius=0.5))
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", n_steps=64, batch_size=64, seed=0)
    model.learn(128)
    buffer = model.rollout_buffer
    alive = buffer.alive.reshape(2, 64, 2)  # get() flattened it env-major: (env, step, agent)
    assert (alive == 0).any(), "some agent should have reached its goal and been removed"
    dones = buffer.dones  # (steps, envs, agents), not flattened
    for env_idx in range(2):
        for agent in range(2):
            column = alive[env_idx, :, agent]
            for t in range(1, 64):
                if column[t - 1] == 1 and column[t] == 0:
                    assert dones[t - 1, env_idx, agent] == 1, "an agent's own end is a terminal for its critic"


@pytest.mark.parametrize("ratio", ["per_agent", "per_dim"])
def test_single_critic_with_per_agent_ratios_puts_its_advantage_in_every_unit(ratio):
    """critic="single" with a ratio per agent or per dimension: each unit's ratio times the summed reward's
    (normalized) advantage, computed by hand (per_dim crashed in the update before)."""
    import torch as th

    from sb3_multicritic.common.distributions import log_prob_per_dim
    from sb3_multicritic.ppo_multicritic.ppo_multicritic import _evaluate_distribution

    env = make_vec_env(lambda: MultiAgentGoalEnv(n_agents=2), n_envs=2, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, critic="single", ratio=ratio, n_steps=32, batch_size=64, seed=0)
    model.learn(128)  # two rollouts and updates, so that the ratios of the last rollout's batch differ from 1
    batch = next(model.rollout_buffer.get(64))
    assert batch.advantages.shape == (64, 1)
    with th.no_grad():
        distribution, _ = _evaluate_distribution(model.policy, batch.observations)
        per_dim = log_prob_per_dim(distribution, batch.actions)
        units = per_dim if ratio == "per_dim" else per_dim.reshape(64, 2, -1).sum(dim=2)
        ratios = th.exp(units - batch.old_log_prob)
        advantage = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
        expected = -th.min(advantage * ratios, advantage * th.clamp(ratios, 0.8, 1.2)).mean()
        _, parts = model._losses(batch, 0.2, None, use_masks=False)
    assert not th.allclose(ratios, th.ones_like(ratios))
    th.testing.assert_close(parts["policy_loss"], expected)
