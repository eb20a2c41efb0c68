"""The hidden layers' ``tanh``: :class:`Bfloat16Tanh` for ``mixed_precision`` policies, :class:`FastTanh` for
``fast_tanh`` ones, and :func:`hidden_activation`, which picks between them and ``activation_fn``."""

from typing import Any

import numba as nb
import numpy as np
import torch as th
from torch import nn

#: Elements per piece of :func:`tanh_via_float32`: its float32 buffer (256 KiB) stays in the core's L2 cache.
_TANH_PIECE = 1 << 16


def tanh_via_float32(inputs: th.Tensor) -> th.Tensor:
    """
    ``tanh`` of a bfloat16 tensor computed in float32 and rounded back, piece by piece: the same values as
    ``torch.tanh`` (which rounds its float32 result too), in about half its time on CPU (PyTorch's vectorized
    ``tanh`` covers float32 only).

    :param inputs: a bfloat16 tensor
    :return: ``torch.tanh(inputs)``, bfloat16, contiguous
    """
    flat = inputs.contiguous().view(-1)
    output = th.empty_like(flat)
    buffer = th.empty(min(_TANH_PIECE, flat.numel()), dtype=th.float32, device=flat.device)
    for start in range(0, flat.numel(), _TANH_PIECE):
        stop = min(start + _TANH_PIECE, flat.numel())
        piece = buffer[: stop - start]
        piece.copy_(flat[start:stop]).tanh_()
        output[start:stop].copy_(piece)
    return output.view(inputs.shape)


class _TanhFromOutput(th.autograd.Function):
    """A ``tanh`` computed by ``forward_fn``, differentiated like ``torch.tanh`` (from its output)."""

    @staticmethod
    def forward(ctx: Any, inputs: th.Tensor, forward_fn: Any) -> th.Tensor:
        output = forward_fn(inputs)
        ctx.save_for_backward(output)
        return output

    @staticmethod
    def backward(ctx: Any, grad_output: th.Tensor) -> tuple[th.Tensor, None]:
        (output,) = ctx.saved_tensors
        return th.ops.aten.tanh_backward(grad_output, output), None


class Bfloat16Tanh(nn.Tanh):
    """``nn.Tanh`` for the hidden layers of a ``mixed_precision`` policy: bfloat16 inputs go through
    :func:`tanh_via_float32` (same values and gradients as ``torch.tanh``), others through ``torch.tanh``."""

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        if inputs.dtype != th.bfloat16 or inputs.device.type != "cpu":
            return super().forward(inputs)
        if th.is_grad_enabled() and inputs.requires_grad:
            return _TanhFromOutput.apply(inputs, tanh_via_float32)
        return tanh_via_float32(inputs)  # the rollout: no graph to record


_F = np.float32
#: Beyond it the rational function is flat (Eigen's clamp); beyond ``_SATURATED`` float32's tanh is exactly +-1.
_CLAMP, _SATURATED, _TINY = _F(7.90531110763549805), _F(9.0), _F(0.0004)
_ALPHA = tuple(
    _F(c)
    for c in (
        4.89352455891786e-03,
        6.37261928875436e-04,
        1.48572235717979e-05,
        5.12229709037114e-08,
        -8.60467152213735e-11,
        2.00018790482477e-13,
        -2.76076847742355e-16,
    )
)
_BETA = tuple(_F(c) for c in (4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06))


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
def _rational_tanh(inputs: np.ndarray, output: np.ndarray) -> None:  # pragma: no cover (compiled)
    a1, a3, a5, a7, a9, a11, a13 = _ALPHA
    b0, b2, b4, b6 = _BETA
    for i in range(inputs.size):
        x = inputs[i]
        v = x if x < _CLAMP else _CLAMP
        v = v if v > -_CLAMP else -_CLAMP
        v2 = v * v
        p = ((((((a13 * v2 + a11) * v2 + a9) * v2 + a7) * v2 + a5) * v2 + a3) * v2 + a1) * v
        q = ((b6 * v2 + b4) * v2 + b2) * v2 + b0
        y = p / q
        y = _F(1.0) if x > _SATURATED else y
        y = _F(-1.0) if x < -_SATURATED else y
        output[i] = x if not (abs(x) >= _TINY) else y  # tanh(x) = x to float32's precision; NaN stays NaN


def rational_tanh(inputs: th.Tensor) -> th.Tensor:
    """
    ``tanh`` of a float32 CPU tensor by the rational approximation Eigen and XLA use on CPU (a degree-13 odd
    polynomial over a degree-6 even one, flat beyond 7.9; exactly +-1 beyond 9, ``x`` itself below 4e-4, NaN for
    NaN), compiled with numba: within 5 ulp of the exact ``tanh`` over every float32 (checked exhaustively; torch's
    own is within 1 ulp), and memory-bound where ``torch.tanh`` on CPU computes in double-float arithmetic, an
    order of magnitude slower.

    :param inputs: a float32 CPU tensor
    :return: a new contiguous float32 tensor
    """
    flat = inputs.detach().contiguous().view(-1)
    output = th.empty_like(flat)
    _rational_tanh(flat.numpy(), output.numpy())
    return output.view(inputs.shape)


def _rational_tanh_bfloat16(inputs: th.Tensor) -> th.Tensor:
    return rational_tanh(inputs.float()).to(th.bfloat16)


class FastTanh(nn.Tanh):
    """``nn.Tanh`` for the hidden layers of a ``fast_tanh`` policy: float32 CPU tensors go through
    :func:`rational_tanh`, differentiated as ``torch.tanh`` is (``1 - tanh(x)**2`` of the output); bfloat16 CPU
    tensors (``mixed_precision``) through it in float32 and rounded back; others through ``torch.tanh``."""

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        if inputs.device.type != "cpu" or inputs.dtype not in (th.float32, th.bfloat16):
            return super().forward(inputs)
        forward_fn = rational_tanh if inputs.dtype == th.float32 else _rational_tanh_bfloat16
        if th.is_grad_enabled() and inputs.requires_grad:
            return _TanhFromOutput.apply(inputs, forward_fn)
        return forward_fn(inputs)  # the rollout: no graph to record


def hidden_activation(activation_fn: type[nn.Module], mixed_precision: bool, fast_tanh: bool = False) -> type[nn.Module]:
    """
    The activation class the hidden layers use: for ``nn.Tanh``, :class:`FastTanh` with ``fast_tanh``, else
    :class:`Bfloat16Tanh` in mixed precision; ``activation_fn`` otherwise.

    :raises ValueError: for ``fast_tanh`` with another activation than ``nn.Tanh``
    """
    if fast_tanh and activation_fn is not nn.Tanh:
        raise ValueError(f"fast_tanh=True replaces nn.Tanh, but activation_fn is {activation_fn.__name__}")
    if fast_tanh:
        return FastTanh
    return Bfloat16Tanh if mixed_precision and activation_fn is nn.Tanh else activation_fn
