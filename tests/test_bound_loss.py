"""The bound loss: a penalty on the Gaussian policy's mean leaving the action bounds (``bound_coef``)."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_multicritic import MultiAgentGoalEnv, MultiCriticPPO


def goal_model(bound_coef: float, **kwargs) -> MultiCriticPPO:
    env = make_vec_env(MultiAgentGoalEnv, n_envs=2, env_kwargs=dict(n_agents=2, **kwargs.pop("env_kwargs", {})))
    kwargs = {**dict(n_steps=32, batch_size=32, n_epochs=1, seed=0), **kwargs}
    return MultiCriticPPO("MlpPolicy", env, bound_coef=bound_coef, **kwargs)


def test_bound_loss_is_the_squared_excess_over_the_bounds():
    model = goal_model(1.0)
    obs = th.zeros(3, 8)
    distribution = model.policy.get_distribution(obs)
    mean = th.tensor([[2.0, -3.0, 0.5, 1.0], [0.0, 0.0, 0.0, 0.0], [-1.5, 1.0, 1.0, 1.25]])
    distribution.distribution.loc = mean  # the Normal's mean
    # excess 1, 2 (first row), 0 (second), 0.5 and 0.25 (third): squares summed per row, averaged over rows
    assert model._bound_loss(distribution).item() == pytest.approx((1 + 4 + 0 + 0.25 + 0.0625) / 3)


def mean_excess(model: MultiCriticPPO) -> float:
    obs = th.as_tensor(np.random.default_rng(1).uniform(-1, 1, (64, 8)), dtype=th.float32)
    with th.no_grad():
        mean = model.policy.get_distribution(obs).distribution.mean
    return float((mean.abs() - 1).clamp(min=0).mean())


@pytest.mark.parametrize("bound_coef", [0.0, 1.0])
def test_training_pulls_a_saturated_mean_back_into_the_bounds(bound_coef):
    """A mean at +-4 explores nothing once the actions are clipped; the bound loss brings it back, PPO alone does not."""
    model = goal_model(bound_coef, learning_rate=1e-2, n_epochs=10)
    with th.no_grad():
        model.policy.action_net.bias.copy_(th.tensor([4.0, -4.0, 4.0, -4.0]))
    before = mean_excess(model)
    model.learn(256)
    after = mean_excess(model)
    assert before > 2.5
    if bound_coef > 0:
        assert after < 0.2 * before
        assert model.logger.name_to_value["train/bound_loss"] > 0
    else:
        assert after > 0.5 * before
        assert "train/bound_loss" not in model.logger.name_to_value


def test_bound_coef_is_saved_and_loaded(tmp_path):
    model = goal_model(0.25)
    model.save(tmp_path / "model.zip")
    assert MultiCriticPPO.load(tmp_path / "model.zip").bound_coef == 0.25


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(bound_coef=-1.0), "bound_coef must be a finite number >= 0, got -1.0"),
        (dict(bound_coef=float("nan")), "bound_coef must be a finite number >= 0"),
        (dict(bound_coef=0.1, use_sde=True), "bound_coef=0.1 needs a diagonal Gaussian policy"),
        (
            dict(bound_coef=0.1, env_kwargs=dict(action_type="multi_discrete")),
            "bound_coef=0.1 needs a diagonal Gaussian policy",
        ),
    ],
)
def test_bound_coef_refuses_what_it_cannot_apply_to(kwargs, match):
    coef = kwargs.pop("bound_coef")
    with pytest.raises(ValueError, match=match):
        goal_model(coef, **kwargs)
