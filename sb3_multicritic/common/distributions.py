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
from torch import nn
from torch.distributions import Normal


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
    raise TypeError(f"Unsupported action space {action_space}: expected Box, Discrete, MultiDiscrete or MultiBinary")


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


class AgentwiseStateDependentNoiseDistribution(StateDependentNoiseDistribution):
    """
    gSDE for an actor shared by ``n_agents`` agents (:class:`~sb3_multicritic.common.policies.AgentwiseMLP`): agent
    i's exploration noise is its own latent times one exploration matrix shared by all agents, i.e. a perturbation
    of the shared action head, so that agents in the same state explore alike and the noise stays consistent over
    ``sde_sample_freq`` steps. ``log_std`` has shape ``(latent_dim_per_agent, action_dim_per_agent)`` (or ``(...,
    1)`` without ``full_std``).

    :param action_dim: dimension of the joint action (``n_agents`` equal slices)
    :param n_agents: number of agents
    :param kwargs: the other arguments of :class:`stable_baselines3.common.distributions.StateDependentNoiseDistribution`
    """

    def __init__(self, action_dim: int, n_agents: int, **kwargs):
        super().__init__(action_dim, **kwargs)
        self.n_agents = n_agents
        self.agent_action_dim = action_dim // n_agents

    def get_std(self, log_std: th.Tensor) -> th.Tensor:
        # Without full_std SB3 broadcasts the (latent, 1) std over the joint action; one agent's slice is the std.
        return super().get_std(log_std)[:, : self.agent_action_dim]

    def proba_distribution_net(self, latent_dim: int, log_std_init: float = -2.0, latent_sde_dim: int | None = None):
        mean_actions_net = nn.Linear(latent_dim, self.action_dim)
        self.latent_sde_dim = (latent_dim if latent_sde_dim is None else latent_sde_dim) // self.n_agents
        log_std = th.ones(self.latent_sde_dim, self.agent_action_dim if self.full_std else 1)
        log_std = nn.Parameter(log_std * log_std_init, requires_grad=True)
        self.sample_weights(log_std)
        return mean_actions_net, log_std

    def _agent_latents(self, latent_sde: th.Tensor) -> th.Tensor:
        """(batch, n_agents * latent) to (batch, n_agents, latent), detached unless ``learn_features``."""
        latent_sde = latent_sde if self.learn_features else latent_sde.detach()
        return latent_sde.reshape(latent_sde.shape[0], self.n_agents, self.latent_sde_dim)

    def proba_distribution(self, mean_actions: th.Tensor, log_std: th.Tensor, latent_sde: th.Tensor):
        self._latent_sde = latent_sde if self.learn_features else latent_sde.detach()
        variance = (self._agent_latents(latent_sde) ** 2 @ self.get_std(log_std) ** 2).flatten(start_dim=1)
        self.distribution = Normal(mean_actions, th.sqrt(variance + self.epsilon))
        return self

    def get_noise(self, latent_sde: th.Tensor) -> th.Tensor:
        latents = self._agent_latents(latent_sde)
        if len(latents) == 1 or len(latents) != len(self.exploration_matrices):
            return (latents @ self.exploration_mat).flatten(start_dim=1)
        return th.bmm(latents, self.exploration_matrices).flatten(start_dim=1)
