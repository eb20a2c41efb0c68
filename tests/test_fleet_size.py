"""``resize_fleet``: a model for another number of agents, with what does not depend on it carried over."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO, resize_fleet


def _env(n_agents: int):
    return make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0, env_kwargs=dict(n_agents=n_agents, remove_on_goal=True))


def _trained(critic: str, **kwargs) -> MultiCriticPPO:
    policy_kwargs = dict(shared_actor=True, net_arch=dict(pi=[16], vf=[16]), **kwargs.pop("policy_kwargs", {}))
    model = MultiCriticPPO(
        "MlpPolicy", _env(2), critic=critic, n_steps=64, batch_size=64, seed=0, policy_kwargs=policy_kwargs, **kwargs
    )
    return model.learn(256)


@pytest.mark.parametrize("pooling", [None, "mean"])
def test_a_shared_actor_and_critic_carry_over_to_a_larger_fleet(pooling):
    model = _trained("shared", normalize_value=True, ent_coef=0.01, policy_kwargs=dict(critic_pooling=pooling))
    resized = resize_fleet(model, _env(4))
    assert resized.n_critics == 4 and resized.critic == "shared" and resized.ent_coef == 0.01
    assert resized.normalize_value and resized.policy.critic_pooling == pooling
    obs = th.randn(8, 2, 4)  # two agents' slots, then the same two again as agents 2 and 3 of the larger fleet
    with th.no_grad():
        mean_old = model.policy.get_distribution(obs.reshape(8, 8)).distribution.mean.reshape(8, 2, 2)
        mean_new = resized.policy.get_distribution(obs.repeat(1, 2, 1).reshape(8, 16)).distribution.mean.reshape(8, 4, 2)
        values_old = model.policy.predict_values(obs.reshape(8, 8))
        values_new = resized.policy.predict_values(obs.repeat(1, 2, 1).reshape(8, 16))
    assert th.allclose(mean_new, mean_old.repeat(1, 2, 1), atol=1e-6), "each agent's action from its own slot"
    std = model.policy.log_std.detach().reshape(2, 2).mean(dim=0)
    assert th.allclose(resized.policy.log_std.detach(), std.repeat(4))
    normalizer_old, normalizer_new = model.policy.value_normalizer, resized.policy.value_normalizer
    assert th.allclose(normalizer_new.mean, normalizer_old.mean.mean().expand(4).to(normalizer_new.mean.dtype))
    if pooling is None:  # each value from its own slot (with pooling the fleet summary differs with the fleet)
        expected = (values_old - normalizer_old.mean.float()) / normalizer_old.std.float()  # the network's own output
        expected = expected * normalizer_new.std[:2].float() + normalizer_new.mean[:2].float()
        assert th.allclose(values_new[:, :2], expected, atol=1e-5)
    resized.learn(128)  # and it trains on


def test_a_critic_that_depends_on_the_fleet_size_starts_fresh_with_a_warning():
    model = _trained("multi")
    with pytest.warns(UserWarning, match=r"resize_fleet: \d+ parameters depend on the number of agents .*value_net"):
        resized = resize_fleet(model, _env(3), n_steps=32)
    assert resized.n_critics == 3 and resized.n_steps == 32
    obs = np.random.default_rng(0).normal(size=(4, 3, 4)).astype(np.float32)
    with th.no_grad():
        mean_new = resized.policy.get_distribution(th.as_tensor(obs.reshape(4, 12))).distribution.mean.reshape(4, 3, 2)
        mean_old = model.policy.get_distribution(th.as_tensor(obs[:, :2].reshape(4, 8))).distribution.mean.reshape(4, 2, 2)
    assert th.allclose(mean_new[:, :2], mean_old, atol=1e-6)


def test_a_joint_actor_does_not_carry_over():
    model = MultiCriticPPO("MlpPolicy", _env(2), critic="multi", n_steps=64, batch_size=64, seed=0)
    with pytest.raises(ValueError, match="resize_fleet needs a model with policy_kwargs shared_actor=True"):
        resize_fleet(model, _env(4))
