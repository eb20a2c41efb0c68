"""A model for another number of agents: :func:`resize_fleet` carries the parameters that do not depend on it."""

import inspect
import warnings
from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import GymEnv

from sb3_multicritic.ppo_multicritic.ppo_multicritic import MultiCriticPPO

#: Constructor arguments the new model takes from its env, not from the old model.
_FROM_THE_ENV = ("self", "policy", "env", "n_critics", "action_groups", "_init_setup_model")
#: Policy arguments the algorithm sets itself.
_SET_BY_THE_ALGORITHM = ("critic", "n_critics", "normalize_value")


def resize_fleet(model: MultiCriticPPO, env: GymEnv, **overrides: Any) -> MultiCriticPPO:
    """
    A new model of ``model``'s class and settings for ``env``, a fleet of another size, with every parameter that
    does not depend on the number of agents copied: the shared actor (``shared_actor=True``: the per-slot network,
    the action head) and its ``log_std`` (each action dimension's mean over the agents, for every agent), and a
    ``critic="shared"`` network with its value statistics (the mean over the agents, for every agent). A critic
    whose shape depends on the number of agents (``"single"``, ``"hybrid"``, ``"multi"``) starts fresh, with a
    warning. The optimizer starts fresh. Train the new model further (a fleet-size curriculum) or evaluate it.

    :param model: a trained model with ``shared_actor=True``
    :param env: the env of the new fleet (its observation and action split into the new number of equal slots)
    :param overrides: constructor arguments that replace ``model``'s (e.g. ``n_steps``, ``batch_size``);
        ``policy_kwargs`` update the model's (e.g. ``dict(fast_tanh=True)``)
    :raises ValueError: when ``model``'s actor depends on the number of agents (``shared_actor=False``)
    """
    if not getattr(model.policy, "shared_actor", False):
        raise ValueError(
            "resize_fleet needs a model with policy_kwargs shared_actor=True: a joint actor's input and output grow "
            "with the number of agents, so none of it carries over"
        )
    names = [name for name in inspect.signature(type(model).__init__).parameters if name not in _FROM_THE_ENV]
    arguments = {name: getattr(model, name) for name in names if hasattr(model, name)}
    policy_kwargs = {k: v for k, v in model.policy_kwargs.items() if k not in _SET_BY_THE_ALGORITHM}
    arguments["policy_kwargs"] = {**policy_kwargs, **overrides.pop("policy_kwargs", {})}
    arguments["device"] = model.device
    resized = type(model)(type(model.policy), env, **{**arguments, **overrides})

    old, new = model.policy.state_dict(), resized.policy.state_dict()
    n_old, n_new, fresh = model.n_critics, resized.n_critics, []
    for key, value in new.items():
        before = old.get(key)
        if before is not None and before.shape == value.shape:
            new[key] = before.clone()
        elif key == "log_std" and before is not None:
            new[key] = before.reshape(n_old, -1).mean(dim=0).repeat(n_new)
        elif key.startswith("value_normalizer.") and before is not None and before.shape == (n_old,):
            new[key] = th.full_like(value, float(before.double().mean()))
        else:
            fresh.append(key)
    resized.policy.load_state_dict(new)
    if fresh:
        warnings.warn(
            f"resize_fleet: {len(fresh)} parameters depend on the number of agents and start fresh "
            f"(critic={model.critic!r}: {', '.join(sorted({key.split('.')[0] for key in fresh}))}); "
            "critic='shared' carries over whole",
            stacklevel=2,
        )
    return resized
