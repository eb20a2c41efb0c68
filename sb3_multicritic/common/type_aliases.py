"""The critic and ratio modes (defined once here) and the named tuples of the multi-critic rollout buffers."""

from typing import Any, Literal, NamedTuple, Protocol, get_args, runtime_checkable

import numpy as np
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


@runtime_checkable
class StepArraysSource(Protocol):
    """
    A VecEnv that keeps its step's info values as arrays with an env axis, beside the per-env info dicts it returns
    (:class:`~sb3_multicritic.common.vec_env.GymnasiumVecEnv`): the trainer and the callbacks read the reward vectors
    and alive masks from the arrays in one piece instead of from every env's dict, when ``step_infos`` is the very
    list the step returned (no wrapper replaced the infos).
    """

    #: the per-env info dicts of the last step (None before the first step after a reset)
    step_infos: list[dict[str, Any]] | None
    #: the last step's per-agent info arrays, ``(n_envs, ...)`` per info key
    step_arrays: dict[str, np.ndarray]
    #: the same arrays of the envs' current episodes' first infos (their resets)
    reset_arrays: dict[str, np.ndarray]
    #: the info keys kept as arrays besides the per-agent ones (a callback adds the keys it reads)
    array_keys: tuple[str, ...]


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
