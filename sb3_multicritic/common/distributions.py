"""Per-dimension log-probabilities of SB3's action distributions."""

import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import (
    BernoulliDistribution,
    CategoricalDistribution,
    DiagGaussianDistribution,
    Distribution,
    MultiCategoricalDistribution,
    StateDependentNoiseDistribution,
)


def n_action_dims(action_space: spaces.Space) -> int:
    """
    Number of independent action dimensions, i.e. of factors in the policy's log-probability.

    :param action_space: Box, Discrete, MultiDiscrete or MultiBinary action space
    :return: ``prod(shape)`` for Box, 1 for Discrete, the number of sub-actions otherwise
    """
    if isinstance(action_space, spaces.Box):
        return int(th.tensor(action_space.shape).prod().item())
    if isinstance(action_space, spaces.Discrete):
        return 1
    if isinstance(action_space, spaces.MultiDiscrete):
        return len(action_space.nvec)
    if isinstance(action_space, spaces.MultiBinary):
        return int(th.tensor(action_space.shape).prod().item())
    raise TypeError(
        f"Unsupported action space {action_space}: expected Box, Discrete, MultiDiscrete or MultiBinary"
    )


def log_prob_per_dim(distribution: Distribution, actions: th.Tensor) -> th.Tensor:
    """
    Log-likelihood of each action dimension, before SB3 sums them.

    ``log_prob_per_dim(d, a).sum(dim=1)`` equals ``d.log_prob(a)``.

    :param distribution: a distribution after ``proba_distribution`` was called
    :param actions: actions of shape (batch, *action_shape)
    :return: tensor of shape (batch, n_dims)
    """
    if isinstance(distribution, StateDependentNoiseDistribution):
        gaussian_actions = actions if distribution.bijector is None else distribution.bijector.inverse(actions)
        log_prob = distribution.distribution.log_prob(gaussian_actions)
        if distribution.bijector is not None:
            log_prob = log_prob - distribution.bijector.log_prob_correction(gaussian_actions)
        return log_prob
    if isinstance(distribution, (DiagGaussianDistribution, BernoulliDistribution)):
        log_prob = distribution.distribution.log_prob(actions)
        return log_prob.reshape(log_prob.shape[0], -1)
    if isinstance(distribution, CategoricalDistribution):
        return distribution.distribution.log_prob(actions).reshape(-1, 1)
    if isinstance(distribution, MultiCategoricalDistribution):
        return th.stack(
            [dist.log_prob(action) for dist, action in zip(distribution.distribution, th.unbind(actions, dim=1))],
            dim=1,
        )
    raise TypeError(f"Per-dimension log-probabilities are not implemented for {type(distribution).__name__}")
