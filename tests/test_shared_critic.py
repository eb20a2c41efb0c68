"""``critic="shared"``: one value network on each agent's slot, equal to a multi-critic whose critic i sees only
agent i's slot; permutation equivariant; no value loss from an absent agent; saved, loaded and launched by the zoo."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.policies import EnsembleCritic, SharedCritic


def _model(critic: str, n_agents: int, **kwargs) -> MultiCriticPPO:
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, seed=0, env_kwargs=dict(n_agents=n_agents, remove_on_goal=True))
    model = MultiCriticPPO("MlpPolicy", env, critic=critic, n_steps=64, batch_size=64, n_epochs=1, seed=0, **kwargs)
    model.set_logger(configure(None, []))
    return model


def _copy_shared_into_multi(shared: MultiCriticPPO, multi: MultiCriticPPO) -> None:
    """The actor copied; critic i of the ensemble = the shared network on agent i's slot, zeros on the others."""
    actor = {key: value for key, value in shared.policy.state_dict().items() if not key.startswith("value_net.")}
    multi.policy.load_state_dict({**multi.policy.state_dict(), **actor})
    critic: SharedCritic = shared.policy.value_net
    ensemble: EnsembleCritic = multi.policy.value_net
    linears = [layer for layer in critic.body.net if isinstance(layer, th.nn.Linear)] + [critic.head]
    slot = critic.body.slot_dim
    with th.no_grad():
        for agent in range(multi.n_critics):
            for index, ((weight, bias), linear) in enumerate(zip(ensemble.member_layers(agent), linears)):
                if index == 0:
                    weight.zero_()
                    weight[agent * slot : (agent + 1) * slot] = linear.weight.T
                else:
                    weight.copy_(linear.weight.T)
                bias.copy_(linear.bias)


@pytest.mark.parametrize("n_agents", [2, 4])
def test_shared_equals_a_multi_critic_that_sees_each_agent_s_slot_only(n_agents):
    shared, multi = _model("shared", n_agents), _model("multi", n_agents)
    shared.learn(128)  # a rollout (with agents removed at their goals) in the buffer, the weights trained
    _copy_shared_into_multi(shared, multi)
    obs = th.as_tensor(shared.rollout_buffer.observations.reshape(-1, 4 * n_agents))
    with th.no_grad():
        values = shared.policy.predict_values(obs)
        assert values.shape == (len(obs), n_agents)
        assert th.allclose(values, multi.policy.predict_values(obs), atol=1e-6)
    for use_masks in (False, True):
        batch = next(shared.rollout_buffer.get(64))
        loss, parts = shared._losses(batch, 0.2, None, use_masks)
        multi_loss, multi_parts = multi._losses(batch, 0.2, None, use_masks)
        assert th.allclose(loss, multi_loss, atol=1e-5)
        assert th.allclose(parts["critic_losses"], multi_parts["critic_losses"], atol=1e-5)
        assert th.allclose(parts["policy_loss"], multi_parts["policy_loss"], atol=1e-6)


def test_its_parameters_do_not_grow_with_the_number_of_agents():
    counts = [sum(p.numel() for p in _model("shared", n).policy.value_net.parameters()) for n in (2, 4, 8)]
    assert counts[0] == counts[1] == counts[2]


def test_permuting_the_agents_permutes_the_values_and_nothing_else():
    model = _model("shared", 4)
    obs = th.randn(16, 4, 4)
    permutation = th.tensor([2, 0, 3, 1])
    with th.no_grad():
        values = model.policy.predict_values(obs.reshape(16, 16))
        permuted = model.policy.predict_values(obs[:, permutation].reshape(16, 16))
    assert th.allclose(permuted, values[:, permutation], atol=1e-6)
    assert not th.allclose(values[:, 0], values[:, 1])  # the values do depend on the slot


def test_an_absent_agent_s_steps_train_no_value():
    model = _model("shared", 3)
    model.learn(64)
    batch = next(model.rollout_buffer.get(64))
    alive = th.ones(64, 3)
    alive[:, 1] = 0.0
    alive[::2, 2] = 0.0
    returns = batch.returns.clone().requires_grad_(True)
    loss = model._losses(batch._replace(alive=alive, returns=returns), 0.2, None, True)[1]["value_loss"]
    (gradient,) = th.autograd.grad(loss, returns)
    assert th.all(gradient[alive == 0] == 0) and th.all(gradient[alive == 1] != 0)


def test_save_load_round_trip_is_exact(tmp_path):
    model = _model("shared", 3, normalize_value=True, policy_kwargs=dict(shared_actor=True))
    model.learn(128)
    model.save(tmp_path / "shared.zip")
    loaded = MultiCriticPPO.load(tmp_path / "shared.zip")
    assert loaded.critic == "shared" and isinstance(loaded.policy.value_net, SharedCritic)
    for (name, expected), (_, actual) in zip(model.policy.state_dict().items(), loaded.policy.state_dict().items()):
        assert th.equal(expected, actual), name
    obs = np.random.default_rng(0).normal(size=(5, 12)).astype(np.float32)
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_the_zoo_launcher_trains_an_entry_with_the_shared_critic(tmp_path):
    from sb3_multicritic.zoo.__main__ import main

    config = tmp_path / "shared.yml"
    config.write_text(
        "sb3_multicritic/MultiAgentGoal-v0:\n  n_envs: 2\n  n_timesteps: 256\n  policy: MlpPolicy\n  critic: shared\n"
        "  normalize_value: true\n  n_steps: 64\n  batch_size: 64\n"
    )
    main(
        ["train", "--algo", "mcppo", "--env", "sb3_multicritic/MultiAgentGoal-v0", "-f", str(tmp_path / "logs")]
        + ["--eval-freq", "-1", "--conf-file", str(config)]
    )
    (zip_path,) = (tmp_path / "logs").glob("mcppo/*/*.zip")
    loaded = MultiCriticPPO.load(zip_path)
    assert loaded.critic == "shared" and loaded.normalize_value and loaded.policy.value_normalizer is not None


def test_it_needs_an_observation_of_equal_agent_slots():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, seed=0, env_kwargs=dict(n_agents=2))
    with pytest.raises(ValueError, match="critic='shared': the observation has 8 values, which do not split into 3"):
        MultiCriticPPO("MlpPolicy", env, critic="shared", n_critics=3, action_groups=[2, 1, 1])


@pytest.mark.parametrize("pooling", ["mean", "max"])
def test_the_fleet_summary_is_the_pooled_latents_of_the_present_agents(pooling):
    model = _model("shared", 4, policy_kwargs=dict(critic_pooling=pooling))
    critic: SharedCritic = model.policy.value_net
    obs = th.randn(8, 4, 4)
    obs[:3, 3] = 0.0  # agent 3 absent in the first three samples
    with th.no_grad():
        values = model.policy.predict_values(obs.reshape(8, 16))
        latent = critic.body(obs.reshape(8, 16)).reshape(8, 4, -1)
        for sample in range(8):
            present = latent[sample, (obs[sample] != 0).any(dim=-1)]
            summary = present.mean(dim=0) if pooling == "mean" else present.max(dim=0).values
            expected = critic.head(th.cat([latent[sample], summary.expand(4, -1)], dim=-1)).squeeze(-1)
            assert th.allclose(values[sample], expected, atol=1e-6)
        permutation = th.tensor([2, 0, 3, 1])
        permuted = model.policy.predict_values(obs[:, permutation].reshape(8, 16))
    assert th.allclose(permuted, values[:, permutation], atol=1e-6)
    # the parameters do not depend on n: the same weights on a fleet of three give the present agents' values
    three = _model("shared", 3, policy_kwargs=dict(critic_pooling=pooling))
    three.policy.value_net.load_state_dict(critic.state_dict())
    with th.no_grad():
        alone = three.policy.predict_values(obs[:3, :3].reshape(3, 12))
    assert th.allclose(alone, values[:3, :3], atol=1e-6)


def test_the_fleet_summary_needs_the_shared_critic():
    with pytest.raises(ValueError, match="critic_pooling='mean' is the shared critic's: it needs critic='shared'"):
        _model("multi", 2, policy_kwargs=dict(critic_pooling="mean"))
    with pytest.raises(ValueError, match=r"Unknown critic_pooling 'sum': expected None or one of \('mean', 'max'\)"):
        _model("shared", 2, policy_kwargs=dict(critic_pooling="sum"))
