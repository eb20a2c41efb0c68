"""chunked_mlp and the policies' slot_chunk_rows: the per-slot networks a block of rows at a time, same values."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.common.activations import FastTanh
from sb3_multicritic.common.chunked_mlp import chunked_mlp
from sb3_multicritic.common.envs import MultiAgentGoalEnv


def _net(activation: type[nn.Module], out_dim: int = 0, dtype: th.dtype = th.float32, bias: bool = True) -> nn.Sequential:
    th.manual_seed(0)
    layers = create_mlp(5, out_dim, [8, 6], activation, with_bias=bias)
    return nn.Sequential(*layers).to(dtype)


@pytest.mark.parametrize("activation", [nn.Tanh, nn.ReLU])
@pytest.mark.parametrize("out_dim", [0, 3])
@pytest.mark.parametrize("bias", [True, False])
def test_gradients_are_those_of_the_function_it_computes(activation, out_dim, bias):
    """gradcheck in float64, with a last block shorter than the others and the input's gradient."""
    net = _net(activation, out_dim, th.float64, bias)
    inputs = th.randn(11, 5, dtype=th.float64, requires_grad=True)
    parameters = tuple(net.parameters())

    def function(inputs, *parameters):
        return chunked_mlp(inputs, net, chunk_rows=4)

    assert th.autograd.gradcheck(function, (inputs, *parameters))
    np.testing.assert_array_equal(chunked_mlp(inputs, net, 4).detach(), net(inputs).detach())


@pytest.mark.parametrize("activation", [nn.Tanh, FastTanh])
def test_float32_values_and_gradients_match_the_sequential(activation):
    net = _net(activation)
    inputs = th.randn(1000, 5)
    weights = th.randn(1000, 6)
    (net(inputs) * weights).sum().backward()
    expected = [parameter.grad.clone() for parameter in net.parameters()]
    net.zero_grad()
    output = chunked_mlp(inputs, net, chunk_rows=128)
    (output * weights).sum().backward()
    np.testing.assert_array_equal(output.detach(), net(inputs).detach())  # the products row by row, as one product
    for got, want in zip((parameter.grad for parameter in net.parameters()), expected):
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)  # summed block by block
    assert not any(parameter.grad is None for parameter in net.parameters())


def test_an_unsupported_layer_is_refused_at_construction():
    env = MultiAgentGoalEnv(n_agents=2)
    with pytest.raises(ValueError, match="each followed by one of Tanh, FastTanh, ReLU, got ELU"):
        MultiCriticPPO(
            "MlpPolicy", env, policy_kwargs=dict(shared_actor=True, activation_fn=nn.ELU, slot_chunk_rows=64)
        )


@pytest.mark.parametrize(
    "policy_kwargs, message",
    [
        (dict(slot_chunk_rows=64), "needs shared_actor=True or critic='shared'"),
        (dict(shared_actor=True, slot_chunk_rows=0), "must be a positive integer or None, got 0"),
        (dict(shared_actor=True, slot_chunk_rows=True), "must be a positive integer or None, got True"),
        (dict(shared_actor=True, slot_chunk_rows=64, mixed_precision=True), "does not combine with mixed_precision"),
        (
            dict(shared_actor=True, slot_chunk_rows=64, neighbor_encoder=dict(own_dim=2, item_dim=2)),
            "does not combine with neighbor_encoder",
        ),
    ],
)
def test_settings_it_cannot_serve_are_refused(policy_kwargs, message):
    with pytest.raises(ValueError, match=message):
        MultiCriticPPO("MlpPolicy", MultiAgentGoalEnv(n_agents=2), policy_kwargs=policy_kwargs)


def _model(slot_chunk_rows, critic="shared", seed=0):
    kwargs = dict(shared_actor=True, fast_tanh=True, net_arch=dict(pi=[32, 32], vf=[32, 32]))
    if slot_chunk_rows is not None:
        kwargs["slot_chunk_rows"] = slot_chunk_rows
    env = MultiAgentGoalEnv(n_agents=3)
    return MultiCriticPPO(
        "MlpPolicy", env, critic=critic, n_steps=64, batch_size=32, n_epochs=2, seed=seed, policy_kwargs=kwargs
    )


@pytest.mark.parametrize("critic", ["shared", "single"])
def test_a_policy_with_it_computes_and_trains_as_without(critic, tmp_path):
    chunked, plain = _model(16, critic), _model(None, critic)
    plain.policy.load_state_dict(chunked.policy.state_dict())  # the same parameters, the same names
    obs = th.as_tensor(np.stack([chunked.observation_space.sample() for _ in range(40)]))
    actions = th.as_tensor(np.stack([chunked.action_space.sample() for _ in range(40)]))
    values, log_prob, _ = chunked.policy.evaluate_actions(obs, actions)
    expected_values, expected_log_prob, _ = plain.policy.evaluate_actions(obs, actions)
    np.testing.assert_allclose(values.detach(), expected_values.detach(), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(log_prob.detach(), expected_log_prob.detach(), rtol=1e-6, atol=1e-5)
    (values.sum() + log_prob.sum()).backward()
    (expected_values.sum() + expected_log_prob.sum()).backward()
    for (name, got), want in zip(chunked.policy.named_parameters(), plain.policy.parameters()):
        np.testing.assert_allclose(got.grad, want.grad, rtol=1e-4, atol=1e-5, err_msg=name)
    chunked.learn(128)
    chunked.save(tmp_path / "chunked.zip")
    loaded = MultiCriticPPO.load(tmp_path / "chunked.zip")
    assert loaded.policy.slot_chunk_rows == 16 and loaded.policy.mlp_extractor.policy_net.chunk_rows == 16
    for got, want in zip(loaded.policy.state_dict().values(), chunked.policy.state_dict().values()):
        np.testing.assert_array_equal(got, want)
