"""The hidden layers' fast ``tanh`` (``policy_kwargs=dict(fast_tanh=True)``)."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO
from sb3_multicritic.common.activations import FastTanh, rational_tanh


def _ulps(approximate: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """Errors in units of the last place of float32 at the exact value."""
    return np.abs(approximate.astype(np.float64) - exact) / np.spacing(np.abs(exact).astype(np.float32))


def test_rational_tanh_is_within_5_ulp_of_tanh_and_odd():
    """Every 61st float32 from 1e-30 to 12 (about 18M values, all binades), and the negatives by symmetry."""
    low, high = np.array([1e-30, 12.0], dtype=np.float32).view(np.int32)
    inputs = np.arange(low, high, 61, dtype=np.int32).view(np.float32)
    output = rational_tanh(th.from_numpy(inputs)).numpy()
    assert _ulps(output, np.tanh(inputs.astype(np.float64))).max() <= 5
    assert np.array_equal(rational_tanh(th.from_numpy(-inputs)).numpy(), -output)
    torch_ulps = _ulps(th.tanh(th.from_numpy(inputs)).numpy(), np.tanh(inputs.astype(np.float64))).max()
    assert torch_ulps <= 1  # what it replaces


def test_rational_tanh_special_values():
    special = th.tensor([0.0, -0.0, 1e-40, -3e-5, 9.5, -9.5, 3e38, float("inf"), -float("inf"), float("nan")])
    output = rational_tanh(special)
    assert th.equal(output[:4], special[:4]) and th.signbit(output[1])  # tanh(x) = x, the sign of zero kept
    assert output[4:9].tolist() == [1.0, -1.0, 1.0, 1.0, -1.0]  # saturated exactly, as torch.tanh
    assert th.isnan(output[9])  # a NaN stays visible


def test_fast_tanh_is_differentiated_as_torch_tanh():
    """The gradient is ``torch.tanh``'s formula on FastTanh's own output, bit for bit, for a strided input; the
    rollout's path (no graph) gives the same values; other dtypes go through torch.tanh."""
    th.manual_seed(0)
    inputs = (3 * th.randn(3, 40_000, 2)).transpose(0, 2).requires_grad_()  # not contiguous
    grad = th.randn(inputs.shape)
    output = FastTanh()(inputs)
    output.backward(grad)
    assert output.shape == inputs.shape and output.dtype == th.float32
    assert th.equal(inputs.grad, th.ops.aten.tanh_backward(grad, output.detach()))
    reference = inputs.detach().clone().requires_grad_()
    th.tanh(reference).backward(grad)
    # the derivative 1 - y**2 moves by at most 2 |dy| <= 2 * 5 ulp of 1
    assert ((inputs.grad - reference.grad).abs() <= 1e-6 * grad.abs()).all()
    with th.no_grad():
        assert th.equal(FastTanh()(inputs), output)
    double = th.randn(7, 3, dtype=th.float64)
    assert th.equal(FastTanh()(double), th.tanh(double))
    half = th.randn(4096).bfloat16()
    assert th.equal(FastTanh()(half), rational_tanh(half.float()).bfloat16())
    assert (FastTanh()(half).float() - th.tanh(half).float()).abs().max() <= 2**-7  # within a bfloat16 ulp


@pytest.mark.parametrize("critic", ["single", "hybrid", "multi", "shared"])
def test_fast_tanh_policy_matches_the_torch_tanh_policy_and_round_trips(tmp_path, critic):
    """Every hidden tanh layer is FastTanh (the saved ``activation_fn`` stays ``nn.Tanh``); with the same weights
    the values and action means are torch.tanh's to float32 rounding; ``fast_tanh`` is saved with the model."""
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2))
    kwargs = dict(shared_actor=critic != "single", net_arch=dict(pi=[32, 32], vf=[32, 32]))
    fast = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=dict(kwargs, fast_tanh=True))
    plain = MultiCriticPPO("MlpPolicy", env, critic=critic, seed=0, policy_kwargs=kwargs)
    fast_layers = sum(isinstance(m, FastTanh) for m in fast.policy.modules())
    assert fast_layers >= 3 and not any(isinstance(m, FastTanh) for m in plain.policy.modules())
    assert not any(type(m) is nn.Tanh for m in fast.policy.modules())
    assert fast.policy._get_constructor_parameters()["activation_fn"] is nn.Tanh
    plain.policy.load_state_dict(fast.policy.state_dict())
    obs = th.randn(64, 8)
    (fast_dist, fast_values), (plain_dist, plain_values) = (
        model.policy.evaluate_distribution(obs) for model in (fast, plain)
    )
    assert th.allclose(fast_values, plain_values, atol=1e-5)
    assert th.allclose(fast_dist.distribution.mean, plain_dist.distribution.mean, atol=1e-5)
    fast.learn(256)
    fast.save(tmp_path / "model.zip")
    loaded = MultiCriticPPO.load(tmp_path / "model.zip")
    assert loaded.policy.fast_tanh and sum(isinstance(m, FastTanh) for m in loaded.policy.modules()) == fast_layers
    actions = [model.predict(obs.numpy(), deterministic=True)[0] for model in (loaded, fast)]
    np.testing.assert_array_equal(*actions)


def test_fast_tanh_with_another_activation_is_refused():
    env = make_vec_env(MultiAgentGoalEnv, n_envs=1, env_kwargs=dict(n_agents=2))
    with pytest.raises(ValueError, match="fast_tanh=True replaces nn.Tanh, but activation_fn is ReLU"):
        MultiCriticPPO("MlpPolicy", env, critic="multi", policy_kwargs=dict(fast_tanh=True, activation_fn=nn.ReLU))
