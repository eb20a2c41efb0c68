"""The critic and ratio modes (defined once here) and the named tuples of the multi-critic rollout buffers."""

from typing import Literal, NamedTuple, get_args

import torch as th
from stable_baselines3.common.type_aliases import TensorDict

#: ``critic``: one value on the summed reward, one network with a value per component, one network per component, or
#: one network shared by the agents and applied to each agent's slot of the observation (a value per agent).
CriticMode = Literal["single", "hybrid", "multi", "shared"]
#: ``ratio``: the PPO ratio over the whole action, per agent's slice, or per action dimension.
RatioMode = Literal["joint", "per_agent", "per_dim"]
CRITIC_MODES: tuple[CriticMode, ...] = get_args(CriticMode)
RATIO_MODES: tuple[RatioMode, ...] = get_args(RatioMode)


def n_value_outputs(critic: CriticMode, n_critics: int) -> int:
    """Values per state: 1 for ``"single"`` (the summed reward's), one per reward component otherwise."""
    return 1 if critic == "single" else n_critics


class MultiCriticRolloutBufferSamples(NamedTuple):
    """A minibatch: the component axis is the last one of values, advantages, returns and alive."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor  # (batch, n_values)
    old_log_prob: th.Tensor  # (batch, n_log_probs)
    advantages: th.Tensor  # (batch, n_values)
    returns: th.Tensor  # (batch, n_values)
    alive: th.Tensor  # (batch, n_critics), 1.0 where the component's agent acted


class MultiCriticDictRolloutBufferSamples(NamedTuple):
    """:class:`MultiCriticRolloutBufferSamples` with Dict observations."""

    observations: TensorDict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    alive: th.Tensor
