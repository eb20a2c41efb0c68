"""Named tuples of the multi-critic rollout buffers."""

from typing import NamedTuple

import torch as th
from stable_baselines3.common.type_aliases import TensorDict


class MultiCriticRolloutBufferSamples(NamedTuple):
    """A minibatch: the component axis is the last one of values, advantages, returns and alive."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor  # (batch, n_critics)
    old_log_prob: th.Tensor  # (batch, n_log_probs)
    advantages: th.Tensor  # (batch, n_critics)
    returns: th.Tensor  # (batch, n_critics)
    alive: th.Tensor  # (batch, n_agents), 1.0 where the component's agent acted


class MultiCriticDictRolloutBufferSamples(NamedTuple):
    """:class:`MultiCriticRolloutBufferSamples` with Dict observations."""

    observations: TensorDict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    alive: th.Tensor
