"""Per-component alive masks: dead agents are left out of the policy loss and of their critic's loss."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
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


def _gradients(ratio: str, report: bool, critic: str = "multi"):
    env = make_vec_env(lambda: SecondAgentDead(MultiAgentGoalEnv(n_agents=2), report), n_envs=2, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, critic=critic, ratio=ratio, n_steps=32, batch_size=64, seed=0)
    model.learn(64)  # one rollout + one update, so that ratios differ from 1 in the next rollout
    _, callback = model._setup_learn(64, None, reset_num_timesteps=False)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, 32)
    batch = next(model.rollout_buffer.get(64))
    model.policy.optimizer.zero_grad()
    loss, parts = model._losses(batch, 0.2, None, use_masks=not model.rollout_buffer.all_alive)
    loss.backward()
    return model, batch, parts


@pytest.mark.parametrize("critic", ["hybrid", "shared"])
def test_an_absent_agent_gives_no_policy_gradient_and_no_value_loss_with_a_hybrid_or_shared_critic(critic):
    model, batch, parts = _gradients("per_dim", report=True, critic=critic)
    assert (batch.alive[:, 1] == 0).all()
    action_grad = model.policy.action_net.weight.grad
    assert action_grad[:2].abs().sum() > 0 and action_grad[2:].abs().sum() == 0
    assert parts["critic_losses"][0] > 0 and parts["critic_losses"][1] == 0
    if critic == "hybrid":  # its head's row of the absent agent gets no gradient; the trunk (agent 0's) does
        assert model.policy.value_net.weight.grad[1].abs().sum() == 0 < model.policy.value_net.weight.grad[0].abs().sum()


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


# ---------------------------------------------------------------------- freeze_absent_critics


def _agent_one_value_state(model):
    """Agent 1's value parameters and their optimizer moments, copied: per stacked tensor its row 1, per member
    module its whole tensors."""
    rows = []
    for parameter, agent in model.policy.agent_value_parameters():
        if agent is not None and agent != 1:
            continue
        state = model.policy.optimizer.state.get(parameter, {})
        pick = (lambda t: t.detach().clone()) if agent == 1 else (lambda t: t.detach()[1].clone())
        rows.append(pick(parameter))
        rows.extend(pick(value) for key, value in sorted(state.items()) if key != "step")
    return rows


@pytest.mark.parametrize(
    "critic, policy_kwargs",
    [("multi", {}), ("multi", dict(critic_net_arch=[[16], [8]])), ("hybrid", {})],
    ids=["multi-ensemble", "multi-list", "hybrid-head"],
)
@pytest.mark.parametrize("freeze", [True, False])
def test_an_absent_agent_s_critic_stays_bit_identical_with_its_optimizer_state(critic, policy_kwargs, freeze):
    """Trained with both agents (so that Adam has moments), then one update with agent 1 absent throughout."""
    both = make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0, env_kwargs=dict(n_agents=2))
    model = MultiCriticPPO(
        "MlpPolicy", both, critic=critic, n_steps=32, batch_size=32, n_epochs=2, seed=0,
        freeze_absent_critics=freeze, policy_kwargs=policy_kwargs,
    )  # fmt: skip
    model.learn(64)
    before = _agent_one_value_state(model)
    assert any(t.abs().sum() > 0 for t in before[1:]), "agent 1 has optimizer moments"
    model.set_env(make_vec_env(lambda: SecondAgentDead(MultiAgentGoalEnv(n_agents=2)), n_envs=2, seed=1))
    model.learn(64, reset_num_timesteps=False)
    after = _agent_one_value_state(model)
    same = all(th.equal(b, a) for b, a in zip(before, after))
    assert same == freeze, "frozen exactly with freeze_absent_critics, moved (Adam's momentum) without"
    if freeze and critic == "multi":
        assert model.logger.name_to_value["train/absent_value_drift"] == 0.0


def test_the_value_drift_of_an_absent_agent_is_logged_and_the_hybrid_trunk_moves_it():
    drift = {}
    for critic in ("multi", "hybrid"):
        both = make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0, env_kwargs=dict(n_agents=2))
        model = MultiCriticPPO("MlpPolicy", both, critic=critic, n_steps=32, batch_size=32, seed=0, freeze_absent_critics=True)
        model.learn(64)
        model.set_env(make_vec_env(lambda: SecondAgentDead(MultiAgentGoalEnv(n_agents=2)), n_envs=2, seed=1))
        model.learn(64, reset_num_timesteps=False)
        drift[critic] = model.logger.name_to_value["train/absent_value_drift"]
    assert drift["multi"] == 0.0 and drift["hybrid"] > 0.0


class SecondAgentJoins(gym.Wrapper):
    """Agent 1 is absent for the first 5 steps of each episode, then joins."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.t = 0
        return obs, self._mark(info)

    def _mark(self, info):
        info["alive"] = np.array([True, self.t >= 5])
        info["reward_vector"] = info["reward_vector"] * info["alive"]
        return info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, reward, terminated, truncated, self._mark(info)


def test_the_value_quality_where_an_agent_joins_is_a_hand_computed_explained_variance():
    env = make_vec_env(lambda: SecondAgentJoins(MultiAgentGoalEnv(n_agents=2, max_episode_steps=20)), n_envs=2, seed=0)
    model = MultiCriticPPO("MlpPolicy", env, critic="multi", n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.learn(128)
    logged = model.logger.name_to_value
    buffer = model.rollout_buffer  # flattened env-major by get(): (env, step)
    alive = buffer.alive.reshape(2, 64, 2)[..., 1] > 0.5
    joins = np.zeros_like(alive)
    joins[:, 1:] = alive[:, 1:] & ~alive[:, :-1]
    values, returns = buffer.values.reshape(2, 64, 2)[..., 1][joins], buffer.returns.reshape(2, 64, 2)[..., 1][joins]
    assert joins.sum() == logged["train/join_steps"] >= 4  # every 20 steps in both envs
    expected = 1 - np.var(returns - values) / np.var(returns)
    assert logged["train/join_explained_variance_1"] == pytest.approx(expected, rel=1e-5)
    assert "train/join_explained_variance_0" not in logged  # agent 0 never joins
