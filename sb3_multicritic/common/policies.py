"""Actor-critic policies with one value output per reward component."""

import warnings
from collections.abc import Sequence
from functools import cache, partial
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    MlpExtractor,
    NatureCNN,
    create_mlp,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_multicritic.common.activations import hidden_activation
from sb3_multicritic.common.chunked_mlp import chunked_mlp, mlp_layers
from sb3_multicritic.common.distributions import (
    AgentwiseStateDependentNoiseDistribution,
)
from sb3_multicritic.common.type_aliases import CRITIC_MODES, CriticMode, n_value_outputs
from sb3_multicritic.common.value_norm import ValueNormalizer

#: torch's probes of a CPU's native bfloat16 matrix products (private: a release that renames one reads as "not native").
_CPU_BFLOAT16_PROBES = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")


@cache
def native_bfloat16(device_type: str) -> bool:
    """
    Whether a device computes bfloat16 matrix products in hardware: a CUDA GPU that supports bfloat16, a CPU with
    AMX or AVX-512 BF16. Elsewhere (e.g. an AVX2-only CPU) oneDNN emulates them, about 20x slower than float32.

    :param device_type: ``"cpu"``, ``"cuda"``, ...
    """
    if device_type == "cuda":
        return th.cuda.is_bf16_supported()
    if device_type == "cpu":
        return any(getattr(th.cpu, probe, lambda: False)() for probe in _CPU_BFLOAT16_PROBES)
    return False


@cache
def _warn_float32_fallback(device_type: str) -> None:
    warnings.warn(
        f"mixed_precision: no native bfloat16 matrix products on this {device_type} device (a CPU needs AMX or AVX-512 "
        "BF16), so the hidden layers run in float32 (emulated bfloat16 would be about 20x slower)",
        stacklevel=3,
    )


def hidden_autocast(device: th.device, enabled: bool) -> th.autocast:
    """
    The region of the hidden layers of a ``mixed_precision`` policy: ``torch.autocast`` to bfloat16 (matrix
    products in bfloat16 with float32 accumulation; parameters, gradients and optimizer state stay float32) where
    the device computes bfloat16 natively (:func:`native_bfloat16`); elsewhere float32, with a warning (once).

    :param device: the device of the inputs
    :param enabled: False: a no-op (float32 throughout)
    """
    if enabled and not native_bfloat16(device.type):
        _warn_float32_fallback(device.type)
        enabled = False
    return th.autocast(device_type=device.type, dtype=th.bfloat16, enabled=enabled)


class MixedPrecisionMlpExtractor(MlpExtractor):
    """SB3's ``MlpExtractor`` whose policy and value networks run under :func:`hidden_autocast`, their latent
    codes returned in float32 (so that the heads after them compute in float32)."""

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        with hidden_autocast(features.device, True):
            return self.policy_net(features).float()

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        with hidden_autocast(features.device, True):
            return self.value_net(features).float()


class EnsembleCritic(nn.Module):
    """
    ``n_critics`` MLP value networks with the same architecture, evaluated as one batched ensemble.

    Every layer is stacked ``(n_critics, h_in, h_out)`` weights (the output layer's ``(n_critics, h)``), one
    ``baddbmm`` each (the shared input is broadcast, not copied). A forward pass costs one set of kernels whatever
    ``n_critics`` is, instead of a Python loop over modules.

    :param n_critics: number of value networks
    :param input_dim: size of the (shared) input features
    :param net_arch: hidden layer sizes of every member
    :param activation_fn: activation between layers
    :param mixed_precision: the hidden layers under :func:`hidden_autocast` (the output layer in float32)
    """

    def __init__(
        self,
        n_critics: int,
        input_dim: int,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module],
        mixed_precision: bool = False,
    ):
        super().__init__()
        self.n_critics = n_critics
        self.mixed_precision = mixed_precision
        self.net_arch = list(net_arch)
        self.activation = hidden_activation(activation_fn, mixed_precision)()
        dims = [input_dim, *self.net_arch]
        # Each layer's weights are (n_critics, in, out); the first layer's are stored input-major, (in, n_critics,
        # out) in memory, so that forward reads them as one (in, n_critics * out) matrix without a copy.
        self.weights = nn.ParameterList(
            [nn.Parameter(th.empty(dims[0], n_critics, dims[1]).transpose(0, 1))] if self.net_arch else []
        )
        self.weights.extend(nn.Parameter(th.empty(n_critics, d_in, d_out)) for d_in, d_out in zip(dims[1:], dims[2:]))
        self.biases = nn.ParameterList([nn.Parameter(th.empty(n_critics, 1, d_out)) for d_out in dims[1:]])
        self.output_weight = nn.Parameter(th.empty(n_critics, dims[-1]))
        self.output_bias = nn.Parameter(th.empty(n_critics))
        self.reset_parameters()

    def member_layers(self, member: int) -> list[tuple[th.Tensor, th.Tensor]]:
        """
        The (weight, bias) of each layer of one member, as views of the stacked parameters.

        :param member: index of the critic
        :return: per layer a weight of shape (in, out) and a bias of shape (out,)
        """
        layers = [(weight[member], bias[member, 0]) for weight, bias in zip(self.weights, self.biases)]
        layers.append((self.output_weight[member].unsqueeze(1), self.output_bias[member : member + 1]))
        return layers

    def reset_parameters(self, hidden_gain: float | None = None, output_gain: float | None = None) -> None:
        """
        Initialize every member like ``nn.Linear`` (default) or orthogonally with the given gains.

        :param hidden_gain: orthogonal gain of the hidden layers (None: PyTorch's default init)
        :param output_gain: orthogonal gain of the output layer
        """
        with th.no_grad():
            for member in range(self.n_critics):
                layers = self.member_layers(member)
                for index, (weight, bias) in enumerate(layers):
                    gain = output_gain if index == len(layers) - 1 else hidden_gain
                    if gain is None:
                        bound = 1.0 / np.sqrt(weight.shape[0])
                        weight.uniform_(-bound, bound)
                        bias.uniform_(-bound, bound)
                    else:
                        # Orthogonal like nn.Linear's (out, in) weight, written through the view.
                        weight.copy_(nn.init.orthogonal_(th.empty(weight.shape[1], weight.shape[0]), gain=gain).T)
                        bias.zero_()

    def forward(self, features: th.Tensor) -> th.Tensor:
        """
        :param features: (batch, input_dim)
        :return: values of shape (batch, n_critics)
        """
        hidden = features.expand(self.n_critics, *features.shape)  # (k, batch, input_dim), a view
        with hidden_autocast(features.device, self.mixed_precision):
            for index, (weight, bias) in enumerate(zip(self.weights, self.biases)):
                if index == 0:
                    # The members share their input: the first layer as one product with the members' weights side
                    # by side, (batch, input_dim) @ (input_dim, k * h) (a view of the input-major weights), 2-3x
                    # faster than a batched product of the broadcast input in bfloat16; its output (batch, k, h) is
                    # read as (k, batch, h) without a copy.
                    k, input_dim, width = weight.shape
                    joint_weight = weight.transpose(0, 1).reshape(input_dim, k * width)
                    hidden = self.activation(th.addmm(bias.view(k * width), features, joint_weight))
                    hidden = hidden.view(-1, k, width).transpose(0, 1)
                else:
                    hidden = self.activation(th.baddbmm(bias, hidden, weight))
        hidden = hidden.float()
        # The output layer as one more batched product: (k, batch, h) @ (k, h, 1); a broadcast multiply and sum
        # costs more, forward and backward.
        values = th.baddbmm(self.output_bias.view(-1, 1, 1), hidden, self.output_weight.unsqueeze(2))  # (k, batch, 1)
        return values.squeeze(2).transpose(0, 1)


class CriticList(nn.Module):
    """
    Independent value networks of different architectures, one output each.

    :param input_dim: size of the (shared) input features
    :param net_archs: hidden layer sizes of each critic
    :param activation_fn: activation between layers
    :param mixed_precision: the hidden layers under :func:`hidden_autocast` (each output layer in float32)
    """

    def __init__(
        self,
        input_dim: int,
        net_archs: Sequence[Sequence[int]],
        activation_fn: type[nn.Module],
        mixed_precision: bool = False,
    ):
        super().__init__()
        activation = hidden_activation(activation_fn, mixed_precision)
        self.critics = nn.ModuleList(nn.Sequential(*create_mlp(input_dim, 1, list(arch), activation)) for arch in net_archs)
        self.mixed_precision = mixed_precision

    def _value(self, critic: nn.Sequential, features: th.Tensor) -> th.Tensor:
        with hidden_autocast(features.device, self.mixed_precision):
            hidden = critic[:-1](features)
        return critic[-1](hidden.float())

    def forward(self, features: th.Tensor) -> th.Tensor:
        """
        :param features: (batch, input_dim)
        :return: values of shape (batch, n_critics)
        """
        return th.cat([self._value(critic, features) for critic in self.critics], dim=1)


class AgentwiseMLP(nn.Module):
    """
    One MLP applied to each agent's slot of a joint input: ``(batch, n_agents * slot_dim)`` to
    ``(batch, n_agents * out_dim)``, agent i's output computed from agent i's slot only, with weights shared by
    all agents. With ``net_arch`` empty it is a shared linear layer to ``out_dim`` (an action head).

    :param n_agents: number of slots
    :param slot_dim: size of each agent's slot
    :param net_arch: hidden layer sizes (each followed by ``activation_fn``)
    :param activation_fn: activation between layers
    :param out_dim: size of a final linear layer per agent (0: none, the last hidden layer is the output)
    :param chunk_rows: evaluate and differentiate the network this many rows (agent slots) at a time
        (:func:`~sb3_multicritic.common.chunked_mlp.chunked_mlp`); None: at once, as ``nn.Sequential`` does
    """

    def __init__(
        self,
        n_agents: int,
        slot_dim: int,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module],
        out_dim: int = 0,
        chunk_rows: int | None = None,
    ):
        super().__init__()
        self.n_agents, self.slot_dim = n_agents, slot_dim
        self.net = nn.Sequential(*create_mlp(slot_dim, out_dim, list(net_arch), activation_fn))
        self.out_dim = out_dim or (net_arch[-1] if net_arch else slot_dim)
        self.chunk_rows = chunk_rows if net_arch else None  # a lone linear layer gains nothing from blocks
        if self.chunk_rows is not None:
            mlp_layers(self.net)  # refuses what chunked_mlp cannot differentiate, now rather than in training

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        slots = inputs.reshape(*inputs.shape[:-1], self.n_agents, self.slot_dim)
        if self.chunk_rows is not None and inputs.dtype == th.float32:
            rows = chunked_mlp(slots.reshape(-1, self.slot_dim), self.net, self.chunk_rows)
            return rows.reshape(*inputs.shape[:-1], -1)
        return self.net(slots).flatten(start_dim=-2)


#: Policy arguments that change how the policy computes, not its parameters: a trained model may take new values
#: (the zoo launcher's ``-i`` takes the entry's, :func:`~sb3_multicritic.resize_fleet` its ``policy_kwargs``').
COMPUTATION_KWARGS = ("mixed_precision", "fast_tanh", "slot_chunk_rows")

#: The shared critic's fleet summaries (``critic_pooling``).
CRITIC_POOLINGS = ("mean", "max")


class SharedCritic(nn.Module):
    """
    One value network shared by the agents (IPPO's shared value, MAPPO with agent-specific inputs): ``body`` maps
    each agent's slot of the joint input to a latent code (an :class:`AgentwiseMLP` or a :class:`NeighborSetMLP`)
    and one linear head gives that agent's value. ``(batch, n_agents * slot_dim)`` to ``(batch, n_agents)``; its
    parameters do not depend on the number of agents.

    With ``pooling`` the head also reads a summary of the whole fleet: the ``"mean"`` or ``"max"`` over the present
    agents of their latent codes (an agent whose slot is all zeros, the fleets' absent drone, is left out; none
    present: zeros), so agent i's value is ``head([h_i, pool_j h_j])``, still equivariant to a permutation of the
    agents.

    :param body: the per-slot network, with ``n_agents`` and ``out_dim`` attributes
    :param mixed_precision: the body under :func:`hidden_autocast` (the head in float32)
    :param pooling: None (default: each value from its own slot only), ``"mean"`` or ``"max"``
    """

    def __init__(self, body: nn.Module, mixed_precision: bool = False, pooling: str | None = None):
        super().__init__()
        if pooling not in (None, *CRITIC_POOLINGS):
            raise ValueError(f"Unknown critic_pooling {pooling!r}: expected None or one of {CRITIC_POOLINGS}")
        self.body, self.mixed_precision, self.pooling = body, mixed_precision, pooling
        self.n_agents, self.latent_dim = int(body.n_agents), int(body.out_dim)  # type: ignore[arg-type]
        self.head = nn.Linear(self.latent_dim * (1 if pooling is None else 2), 1)

    def forward(self, features: th.Tensor) -> th.Tensor:
        """
        :param features: (batch, n_agents * slot_dim), the agents' slots in order
        :return: values of shape (batch, n_agents), agent i's from its own slot
        """
        with hidden_autocast(features.device, self.mixed_precision):
            latent = self.body(features)
        latent = latent.float().reshape(*features.shape[:-1], self.n_agents, self.latent_dim)
        if self.pooling is not None:
            slots = features.reshape(*features.shape[:-1], self.n_agents, -1)
            present = (slots != 0).any(dim=-1, keepdim=True)  # (batch, n_agents, 1)
            if self.pooling == "mean":
                summary = (latent * present).sum(dim=-2) / present.sum(dim=-2).clamp(min=1)
            else:
                summary = latent.masked_fill(~present, -th.inf).amax(dim=-2)
                summary = th.where(present.any(dim=-2), summary, th.zeros_like(summary))
            latent = th.cat([latent, summary.unsqueeze(-2).expand_as(latent)], dim=-1)
        return self.head(latent).squeeze(-1)


POOLINGS = ("max", "mean", "sum")


class NeighborSetMLP(nn.Module):
    """
    A shared actor whose agent slot is the agent's own features followed by ``k`` items of ``item_dim`` values
    (its neighbours): each item goes through one encoder MLP, the encodings are pooled over the items (deep
    sets: the output does not depend on the items' order), and ``net_arch`` runs on the own features with the
    pooled encoding. ``(batch, n_agents * slot_dim)`` to ``(batch, n_agents * out_dim)``, weights shared by all
    agents and items.

    :param n_agents: number of slots
    :param slot_dim: size of each agent's slot, ``own_dim + k * item_dim`` with ``k >= 1``
    :param own_dim: size of the agent's own features at the start of its slot
    :param item_dim: size of each item after them
    :param encoder_arch: hidden sizes of the item encoder (at least one layer; the last is the encoding's size)
    :param pooling: ``"max"``, ``"mean"`` or ``"sum"`` over the items
    :param net_arch: hidden sizes after the pooling (each followed by ``activation_fn``)
    :param activation_fn: activation between layers
    """

    def __init__(
        self,
        n_agents: int,
        slot_dim: int,
        own_dim: int,
        item_dim: int,
        encoder_arch: Sequence[int],
        pooling: str,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module],
    ):
        super().__init__()
        if pooling not in POOLINGS:
            raise ValueError(f"neighbor_encoder: unknown pooling {pooling!r}, expected one of {POOLINGS}")
        if not encoder_arch:
            raise ValueError("neighbor_encoder: net_arch needs at least one layer (the encoding's size)")
        if own_dim < 0 or item_dim < 1 or slot_dim <= own_dim or (slot_dim - own_dim) % item_dim:
            raise ValueError(
                f"neighbor_encoder: an agent slot of {slot_dim} values does not split into own_dim={own_dim} "
                f"values and one or more items of item_dim={item_dim}"
            )
        self.n_agents, self.slot_dim, self.own_dim, self.item_dim = n_agents, slot_dim, own_dim, item_dim
        self.n_items, self.pooling = (slot_dim - own_dim) // item_dim, pooling
        self.encoder = nn.Sequential(*create_mlp(item_dim, 0, list(encoder_arch), activation_fn))
        self.net = nn.Sequential(*create_mlp(own_dim + encoder_arch[-1], 0, list(net_arch), activation_fn))
        self.out_dim = net_arch[-1] if net_arch else own_dim + encoder_arch[-1]

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        slots = inputs.reshape(*inputs.shape[:-1], self.n_agents, self.slot_dim)
        own, items = slots[..., : self.own_dim], slots[..., self.own_dim :]
        encoded = self.encoder(items.reshape(*items.shape[:-1], self.n_items, self.item_dim))
        if self.pooling == "max":
            pooled = encoded.amax(dim=-2)
        else:
            pooled = encoded.mean(dim=-2) if self.pooling == "mean" else encoded.sum(dim=-2)
        return self.net(th.cat([own, pooled], dim=-1)).flatten(start_dim=-2)


def _normalize_critic_net_arch(critic_net_arch: Any, n_critics: int) -> list[int] | list[list[int]]:
    """Validate ``critic_net_arch``: one list of ints for all critics, or one list per critic."""
    if critic_net_arch is None:
        return [64, 64]
    arch = list(critic_net_arch)
    if all(isinstance(size, (int, np.integer)) for size in arch):
        return [int(size) for size in arch]
    if all(isinstance(sub, (list, tuple)) for sub in arch):
        if len(arch) != n_critics:
            raise ValueError(f"critic_net_arch gives {len(arch)} architectures, expected one per critic ({n_critics})")
        return [[int(size) for size in sub] for sub in arch]
    raise ValueError(f"critic_net_arch must be a list of layer sizes or a list of such lists, got {critic_net_arch!r}")


_NEIGHBOR_ENCODER_KEYS = ("own_dim", "item_dim", "net_arch", "pooling")


def _normalize_neighbor_encoder(neighbor_encoder: dict[str, Any] | None, per_slot: bool) -> dict[str, Any] | None:
    """Validate ``neighbor_encoder`` and fill in its defaults (``net_arch`` [64], ``pooling`` "max").

    :param per_slot: whether a network runs on the agents' slots (``shared_actor`` or ``critic="shared"``)
    """
    if neighbor_encoder is None:
        return None
    if not per_slot:
        raise ValueError(
            "neighbor_encoder encodes the neighbours in an agent's slot: it needs shared_actor=True or critic='shared'"
        )
    if not isinstance(neighbor_encoder, dict):
        raise ValueError(f"neighbor_encoder must be a dict with keys {_NEIGHBOR_ENCODER_KEYS}, got {neighbor_encoder!r}")
    unknown = sorted(set(neighbor_encoder) - set(_NEIGHBOR_ENCODER_KEYS))
    missing = [key for key in ("own_dim", "item_dim") if key not in neighbor_encoder]
    if unknown or missing:
        raise ValueError(
            f"neighbor_encoder: unknown keys {unknown}, missing keys {missing}; expected {_NEIGHBOR_ENCODER_KEYS} "
            "(own_dim and item_dim required)"
        )
    encoder = {"net_arch": [64], "pooling": "max", **neighbor_encoder}
    return {
        **encoder,
        "own_dim": int(encoder["own_dim"]),
        "item_dim": int(encoder["item_dim"]),
        "net_arch": [int(size) for size in encoder["net_arch"]],
    }


def _check_agent_slots(
    observation_space: spaces.Space, action_space: spaces.Space | None, n_agents: int, what: str = "shared_actor"
) -> None:
    """Refuse ``what`` (``shared_actor``, or ``critic='shared'`` with ``action_space`` None) where the observation or
    the action does not split into ``n_agents`` equal slots."""
    if n_agents < 2:
        raise ValueError(f"{what} needs one slot per agent and at least 2 agents (n_critics), got n_critics={n_agents}")
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise ValueError(f"{what} needs a Box action space, got {action_space}")
    if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
        raise ValueError(f"{what} needs a flat Box observation space, got {observation_space}")
    sizes = [("observation", observation_space.shape[0])]
    if action_space is not None:
        sizes.append(("action", get_action_dim(action_space)))
    for name, size in sizes:
        if size % n_agents:
            raise ValueError(f"{what}: the {name} has {size} values, which do not split into {n_agents} equal agent slots")


def _check_slot_chunk_rows(slot_chunk_rows: Any, policy: "MultiCriticPolicy") -> int | None:
    """``slot_chunk_rows`` as an int (or None), or a ValueError naming why the policy cannot use it."""
    if slot_chunk_rows is None:
        return None
    if isinstance(slot_chunk_rows, bool) or not isinstance(slot_chunk_rows, (int, np.integer)) or slot_chunk_rows < 1:
        raise ValueError(f"slot_chunk_rows must be a positive integer or None, got {slot_chunk_rows!r}")
    if not (policy.shared_actor or policy.critic == "shared"):
        raise ValueError("slot_chunk_rows applies to the per-slot networks: it needs shared_actor=True or critic='shared'")
    if policy.neighbor_encoder is not None:
        raise ValueError("slot_chunk_rows evaluates the plain per-slot MLP: it does not combine with neighbor_encoder")
    if policy.mixed_precision:
        raise ValueError("slot_chunk_rows runs in float32: it does not combine with mixed_precision")
    return int(slot_chunk_rows)


class MultiCriticPolicy(ActorCriticPolicy):
    """
    Actor-critic policy whose value function has one output per reward component.

    The actor is SB3's (``net_arch["pi"]``, ``action_net``, ``log_std``). The critic depends on ``critic``:

    - ``"single"``: SB3's value network, one output (identical to ``ActorCriticPolicy``);
    - ``"hybrid"``: one value network (``net_arch["vf"]``) with a head of ``n_critics`` outputs;
    - ``"multi"``: ``n_critics`` independent value networks on the features, as a batched
      :class:`EnsembleCritic` when they share ``critic_net_arch``, a :class:`CriticList` otherwise;
    - ``"shared"``: one value network (``critic_net_arch``) applied to each agent's slot of the observation, one
      value per agent (a :class:`SharedCritic`; the slot contract of ``shared_actor``, with ``neighbor_encoder``
      when given). Its parameters do not grow with ``n_critics``.

    :param critic: ``"single"``, ``"hybrid"``, ``"multi"`` or ``"shared"``
    :param n_critics: number of reward components (value outputs of hybrid and multi)
    :param critic_net_arch: hidden sizes of each value network of ``"multi"``: one list for all critics
        or one list per critic. Defaults to ``net_arch["vf"]``.
    :param shared_actor: the actor as one MLP (``net_arch["pi"]``, then a linear action head) applied to each
        agent's slot of the observation, giving that agent's slice of the action, its weights shared by the
        ``n_critics`` agents (an :class:`AgentwiseMLP`). Needs an observation and a Box action that split into
        ``n_critics`` equal slots, the observation as the agents' slots in order (for the quadcopter fleets:
        ``observe_neighbors`` >= 1, so that a drone's slot shows the others). The critics are unchanged. With
        ``use_sde`` the noise is an :class:`AgentwiseStateDependentNoiseDistribution`.
    :param neighbor_encoder: with ``shared_actor`` (and for ``critic="shared"``'s network, which then has one of its
        own), a permutation-invariant encoder of the items (neighbours)
        after each agent's own features (a :class:`NeighborSetMLP`): a dict with ``own_dim`` and ``item_dim``
        (for the quadcopter fleets with ``observe_neighbors``: 15 and 6), ``net_arch`` (the item encoder's
        hidden sizes, default ``[64]``) and ``pooling`` (``"max"``, the default, ``"mean"`` or ``"sum"``).
        ``net_arch["pi"]`` then runs on the own features with the pooled encoding. None: the plain shared MLP.
    :param critic_pooling: with ``critic="shared"``, a summary of the fleet beside each agent's latent code: the
        ``"mean"`` or ``"max"`` over the present agents (:class:`SharedCritic`). None (default): each value from its
        own slot only.
    :param mixed_precision: the hidden layers of actor and critics under ``torch.autocast`` to bfloat16 (see
        :func:`hidden_autocast`); the heads (action mean, values), the distribution and the losses stay float32.
        On a CPU with AMX or AVX512-BF16 the update runs up to 1.6x faster (the most for many critics on a wide
        joint observation: ``benchmarks/bench_train.py --mixed-precision``). Where the device has no native
        bfloat16 products (:func:`native_bfloat16`; e.g. an AVX2-only CPU, where they would be about 20x slower)
        the hidden layers run in float32 and a warning says so; the setting is kept (saved with the model, it
        takes effect again on a machine that has them). False (default): float32, as SB3.
    :param fast_tanh: the hidden layers' ``nn.Tanh`` as :class:`~sb3_multicritic.common.activations.FastTanh` (a
        rational approximation within 5 ulp of ``tanh``, differentiated as ``torch.tanh`` is): about 1.2x the
        training steps/s on CPU, where ``torch.tanh`` takes a fifth of an update (``benchmarks/bench_train.py
        --fast-tanh``). False (default): ``torch.tanh``, so that ``critic="single"`` stays SB3's PPO bit for bit.
    :param slot_chunk_rows: the per-slot networks (the ``shared_actor``'s body, ``critic="shared"``'s) evaluated and
        differentiated this many rows (agent slots of the batch) at a time, each block's activations kept in the
        core's cache (:func:`~sb3_multicritic.common.chunked_mlp.chunked_mlp`; ``benchmarks/bench_train.py
        --slot-chunk-rows``); float32 only, not with ``neighbor_encoder`` or ``mixed_precision``. The same values to
        float32 rounding. None (default): at once, as ``nn.Sequential``.
    :param normalize_value: the value networks predict normalized values (a :class:`ValueNormalizer` per value output,
        ``value_normalizer``, whose statistics :class:`~sb3_multicritic.MultiCriticPPO` updates); the policy's values
        (``forward``, ``predict_values``, ``evaluate_actions``) stay in the reward's units. False (default): SB3's.
    :param kwargs: all other arguments of :class:`stable_baselines3.common.policies.ActorCriticPolicy`
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        *args: Any,
        critic: CriticMode = "single",
        n_critics: int = 1,
        critic_net_arch: list[int] | list[list[int]] | None = None,
        shared_actor: bool = False,
        neighbor_encoder: dict[str, Any] | None = None,
        critic_pooling: str | None = None,
        mixed_precision: bool = False,
        fast_tanh: bool = False,
        slot_chunk_rows: int | None = None,
        normalize_value: bool = False,
        **kwargs: Any,
    ):
        if critic not in CRITIC_MODES:
            raise ValueError(f"Unknown critic {critic!r}: expected one of {CRITIC_MODES}")
        if int(n_critics) < 1:
            raise ValueError(f"n_critics must be a positive integer, got {n_critics!r}")
        self.critic: CriticMode = critic
        self.n_critics = int(n_critics)
        if critic_net_arch is None and isinstance(net_arch, dict) and "vf" in net_arch:
            critic_net_arch = net_arch["vf"]
        self.critic_net_arch = _normalize_critic_net_arch(critic_net_arch, self.n_critics)
        if critic == "hybrid" and isinstance(self.critic_net_arch[0], list):
            raise ValueError("critic='hybrid' has one value network: critic_net_arch must be a single list of layer sizes")
        if critic == "shared" and isinstance(self.critic_net_arch[0], list):
            raise ValueError("critic='shared' has one value network: critic_net_arch must be a single list of layer sizes")
        self.shared_actor = bool(shared_actor)
        if self.shared_actor:
            _check_agent_slots(observation_space, action_space, self.n_critics)
        if critic == "shared":
            _check_agent_slots(observation_space, None, self.n_critics, what="critic='shared'")
        self.neighbor_encoder = _normalize_neighbor_encoder(neighbor_encoder, self.shared_actor or critic == "shared")
        if critic_pooling is not None and critic != "shared":
            raise ValueError(
                f"critic_pooling={critic_pooling!r} is the shared critic's: it needs critic='shared', got {critic!r}"
            )
        if critic_pooling not in (None, *CRITIC_POOLINGS):
            raise ValueError(f"Unknown critic_pooling {critic_pooling!r}: expected None or one of {CRITIC_POOLINGS}")
        self.critic_pooling = critic_pooling
        self.mixed_precision = bool(mixed_precision)
        self.fast_tanh = bool(fast_tanh)
        self.hidden_activation_fn = hidden_activation(activation_fn, self.mixed_precision, self.fast_tanh)
        self.slot_chunk_rows = _check_slot_chunk_rows(slot_chunk_rows, self)
        self.normalize_value = bool(normalize_value)
        super().__init__(observation_space, action_space, lr_schedule, net_arch, activation_fn, *args, **kwargs)

    @property
    def n_value_outputs(self) -> int:
        """Number of values the critic returns per state (1 for ``"single"``)."""
        return n_value_outputs(self.critic, self.n_critics)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            critic=self.critic,
            n_critics=self.n_critics,
            critic_net_arch=self.critic_net_arch,
            shared_actor=self.shared_actor,
            neighbor_encoder=self.neighbor_encoder,
            critic_pooling=self.critic_pooling,
            mixed_precision=self.mixed_precision,
            fast_tanh=self.fast_tanh,
            slot_chunk_rows=self.slot_chunk_rows,
            normalize_value=self.normalize_value,
        )
        return data

    def _build_mlp_extractor(self) -> None:
        net_arch = self.net_arch
        pi_arch, vf_arch = (
            (net_arch.get("pi", []), net_arch.get("vf", [])) if isinstance(net_arch, dict) else (net_arch, net_arch)
        )
        if self.critic in ("multi", "shared"):
            vf_arch = []  # the value networks live in ``value_net``; the extractor only feeds them the features
        elif self.critic == "hybrid":
            vf_arch = self.critic_net_arch
        # A shared actor replaces the extractor's policy network below; the extractor then passes the features on.
        actor_arch = [] if self.shared_actor else pi_arch
        extractor_class = MixedPrecisionMlpExtractor if self.mixed_precision else MlpExtractor
        activation_fn = self.hidden_activation_fn
        self.mlp_extractor = extractor_class(
            self.features_dim,
            net_arch=dict(pi=list(actor_arch), vf=list(vf_arch)),
            activation_fn=activation_fn,
            device=self.device,
        )
        if self.shared_actor:
            actor = self._slot_network(pi_arch, activation_fn)
            self.mlp_extractor.policy_net = actor.to(self.device)
            self.mlp_extractor.latent_dim_pi = self.n_critics * actor.out_dim

    def _slot_network(self, net_arch: list[int], activation_fn: type[nn.Module]) -> nn.Module:
        """One network applied to each agent's slot of the features: an :class:`AgentwiseMLP`, or a
        :class:`NeighborSetMLP` with ``neighbor_encoder`` (the shared actor's body, and the shared critic's)."""
        slot_dim = self.features_dim // self.n_critics
        if self.neighbor_encoder is None:
            return AgentwiseMLP(self.n_critics, slot_dim, net_arch, activation_fn, chunk_rows=self.slot_chunk_rows)
        encoder = self.neighbor_encoder
        return NeighborSetMLP(
            self.n_critics,
            slot_dim,
            encoder["own_dim"],
            encoder["item_dim"],
            encoder["net_arch"],
            encoder["pooling"],
            net_arch,
            activation_fn,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        if self.shared_actor and self.use_sde:
            self.action_dist = AgentwiseStateDependentNoiseDistribution(
                get_action_dim(self.action_space), self.n_critics, **(self.dist_kwargs or {})
            )
        super()._build(lr_schedule)
        if self.critic != "single" or self.shared_actor:
            if self.shared_actor:
                latent_per_agent = self.mlp_extractor.policy_net.out_dim
                action_per_agent = get_action_dim(self.action_space) // self.n_critics
                self.action_net = AgentwiseMLP(
                    self.n_critics, latent_per_agent, [], self.activation_fn, out_dim=action_per_agent
                )
                if self.ortho_init:
                    self.action_net.apply(partial(self.init_weights, gain=0.01))
                self.action_net.to(self.device)
            if self.critic != "single":
                self._build_value_net()
            self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        self.value_normalizer: ValueNormalizer | None = None
        if self.normalize_value:  # buffers, no parameters: the optimizer is unchanged
            self.value_normalizer = ValueNormalizer(self.n_value_outputs).to(self.device)
            self.value_net.register_forward_hook(self._denormalize_values)

    def _denormalize_values(self, module: nn.Module, inputs: Any, output: th.Tensor) -> th.Tensor:
        """Forward hook of ``value_net`` (with ``normalize_value``): its normalized output in the reward's units."""
        assert self.value_normalizer is not None
        return self.value_normalizer.denormalize(output)

    def _build_value_net(self) -> None:
        latent_dim_vf = self.mlp_extractor.latent_dim_vf
        if self.critic == "shared":
            body = self._slot_network(list(self.critic_net_arch), self.hidden_activation_fn)
            self.value_net = SharedCritic(body, self.mixed_precision, self.critic_pooling)
            if self.ortho_init:
                body.apply(partial(self.init_weights, gain=np.sqrt(2)))
                self.value_net.head.apply(partial(self.init_weights, gain=1))
        elif self.critic == "hybrid":
            self.value_net = nn.Linear(latent_dim_vf, self.n_critics)
            if self.ortho_init:
                self.value_net.apply(lambda module: self.init_weights(module, gain=1))
        elif isinstance(self.critic_net_arch[0], list):
            self.value_net = CriticList(latent_dim_vf, self.critic_net_arch, self.hidden_activation_fn, self.mixed_precision)
            if self.ortho_init:
                for critic in self.value_net.critics:
                    critic[:-1].apply(lambda module: self.init_weights(module, gain=np.sqrt(2)))
                    critic[-1].apply(lambda module: self.init_weights(module, gain=1))
        else:
            self.value_net = EnsembleCritic(
                self.n_critics, latent_dim_vf, self.critic_net_arch, self.hidden_activation_fn, self.mixed_precision
            )
            if self.ortho_init:
                self.value_net.reset_parameters(hidden_gain=np.sqrt(2), output_gain=1.0)
        self.value_net.to(self.device)

    def agent_value_parameters(self) -> list[tuple[nn.Parameter, int | None]]:
        """
        The value parameters that belong to one agent's value output: ``(parameter, i)`` for a parameter wholly
        agent i's (a :class:`CriticList` member), ``(parameter, None)`` for one whose first axis indexes the agents
        (an :class:`EnsembleCritic`'s stacked layers, the hybrid head's rows). Empty for ``"single"`` and
        ``"shared"``, and the hybrid trunk is no agent's: their parameters serve every agent.
        """
        if self.critic == "hybrid":
            return [(parameter, None) for parameter in self.value_net.parameters()]
        if isinstance(self.value_net, EnsembleCritic):
            return [(parameter, None) for parameter in self.value_net.parameters()]
        if isinstance(self.value_net, CriticList):
            return [(parameter, i) for i, critic in enumerate(self.value_net.critics) for parameter in critic.parameters()]
        return []

    def evaluate_distribution(self, obs: PyTorchObs) -> tuple[Distribution, th.Tensor]:
        """
        One forward pass through actor and critics.

        :param obs: observation batch
        :return: the action distribution and the values, shape (batch, n_value_outputs)
        """
        features = self.extract_features(obs)
        if self.share_features_extractor:
            latent_pi, latent_vf = self.mlp_extractor(features)
        else:
            pi_features, vf_features = features
            latent_pi = self.mlp_extractor.forward_actor(pi_features)
            latent_vf = self.mlp_extractor.forward_critic(vf_features)
        return self._get_action_dist_from_latent(latent_pi), self.value_net(latent_vf)


class MultiCriticCnnPolicy(MultiCriticPolicy):
    """:class:`MultiCriticPolicy` with SB3's ``NatureCNN`` features extractor (image observations)."""

    def __init__(self, *args: Any, features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class MultiCriticMultiInputPolicy(MultiCriticPolicy):
    """:class:`MultiCriticPolicy` with SB3's ``CombinedExtractor`` (Dict observations)."""

    def __init__(self, *args: Any, features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


__all__ = [
    "AgentwiseMLP",
    "CriticList",
    "EnsembleCritic",
    "MultiCriticCnnPolicy",
    "MultiCriticMultiInputPolicy",
    "MultiCriticPolicy",
    "NeighborSetMLP",
    "SharedCritic",
]
