"""
An MLP evaluated and differentiated a block of rows at a time (:func:`chunked_mlp`): the per-slot networks of the
shared actor and the shared critic run on ``batch * n_agents`` rows (65,536 for a minibatch of 2,048 at 32 drones),
whose activations, layer by layer, are tens of MiB; autograd streams each of them through memory several times per
update. Here every layer's product, activation and, in the backward pass, activation derivative and products run on
one block of rows while it is in the core's cache. Same values, to float32 rounding (the weight gradients are summed
block by block).
"""

from typing import Any

import torch as th
from torch import nn
from torch.autograd.function import once_differentiable

from sb3_multicritic.common.activations import FastTanh, _rational_tanh

#: The activations :func:`chunked_mlp` differentiates from their output.
CHUNKED_ACTIVATIONS = (nn.Tanh, FastTanh, nn.ReLU)


def _activate(activation: nn.Module | None, inputs: th.Tensor, output: th.Tensor) -> None:
    """``output[:] = activation(inputs)`` (``inputs`` itself for None)."""
    if activation is None:
        output.copy_(inputs)
    elif isinstance(activation, FastTanh) and inputs.dtype == th.float32 and inputs.device.type == "cpu":
        _rational_tanh(inputs.view(-1).numpy(), output.view(-1).numpy())
    elif isinstance(activation, nn.Tanh):
        th.tanh(inputs, out=output)
    else:
        th.clamp_min(inputs, 0.0, out=output)


def _activation_backward(activation: nn.Module | None, grad: th.Tensor, output: th.Tensor) -> th.Tensor:
    """The gradient before the activation from the gradient after it and its output, as autograd computes it."""
    if activation is None:
        return grad
    if isinstance(activation, nn.Tanh):
        return th.ops.aten.tanh_backward(grad, output)
    return th.ops.aten.threshold_backward(grad, output, 0.0)


def mlp_layers(net: nn.Sequential) -> list[tuple[nn.Linear, nn.Module | None]]:
    """
    The (linear, activation or None) pairs of an MLP built of ``nn.Linear`` layers, each followed by at most one
    of :data:`CHUNKED_ACTIVATIONS` (SB3's ``create_mlp``).

    :raises ValueError: for another module or activation
    """
    layers: list[tuple[nn.Linear, nn.Module | None]] = []
    for module in net:
        if isinstance(module, nn.Linear):
            layers.append((module, None))
        elif isinstance(module, CHUNKED_ACTIVATIONS) and layers and layers[-1][1] is None:
            layers[-1] = (layers[-1][0], module)
        else:
            names = ", ".join(kind.__name__ for kind in CHUNKED_ACTIVATIONS)
            raise ValueError(
                f"slot_chunk_rows evaluates MLPs of nn.Linear layers each followed by one of {names}, got "
                f"{type(module).__name__} in {net}"
            )
    return layers


class _ChunkedMLP(th.autograd.Function):
    @staticmethod
    def forward(ctx: Any, inputs: th.Tensor, layers: list, chunk_rows: int, *parameters: th.Tensor) -> th.Tensor:
        outputs = [inputs.new_empty(inputs.shape[0], linear.out_features) for linear, _ in layers]
        for start in range(0, inputs.shape[0], chunk_rows):
            block = inputs[start : start + chunk_rows]
            for (linear, activation), output in zip(layers, outputs):
                rows = output[start : start + chunk_rows]
                if linear.bias is None:
                    product = block @ linear.weight.t()
                else:
                    product = th.addmm(linear.bias, block, linear.weight.t())
                _activate(activation, product, rows)
                block = rows
        ctx.layers, ctx.chunk_rows = layers, chunk_rows
        ctx.save_for_backward(inputs, *outputs)
        return outputs[-1]

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad_output: th.Tensor) -> tuple[th.Tensor | None, ...]:
        inputs, *outputs = ctx.saved_tensors
        layers, chunk_rows = ctx.layers, ctx.chunk_rows
        grad_output = grad_output.contiguous()
        weight_grads = [th.zeros_like(linear.weight) for linear, _ in layers]
        bias_grads = [None if linear.bias is None else th.zeros_like(linear.bias) for linear, _ in layers]
        input_grad = th.empty_like(inputs) if ctx.needs_input_grad[0] else None
        for start in range(0, inputs.shape[0], chunk_rows):
            stop = start + chunk_rows
            grad = grad_output[start:stop]
            for index in range(len(layers) - 1, -1, -1):
                linear, activation = layers[index]
                grad = _activation_backward(activation, grad, outputs[index][start:stop])
                below = inputs[start:stop] if index == 0 else outputs[index - 1][start:stop]
                th.addmm(weight_grads[index], grad.t(), below, out=weight_grads[index])  # counted as a product
                if bias_grads[index] is not None:
                    bias_grads[index] += grad.sum(dim=0)
                if index > 0:
                    grad = grad @ linear.weight
                elif input_grad is not None:
                    th.mm(grad, linear.weight, out=input_grad[start:stop])
        parameter_grads = []
        for weight_grad, bias_grad in zip(weight_grads, bias_grads):
            parameter_grads.append(weight_grad)
            if bias_grad is not None:
                parameter_grads.append(bias_grad)
        return (input_grad, None, None, *parameter_grads)


def chunked_mlp(inputs: th.Tensor, net: nn.Sequential, chunk_rows: int) -> th.Tensor:
    """
    ``net(inputs)`` for a 2-d ``inputs``, ``chunk_rows`` rows at a time in the forward and the backward pass
    (gradients with respect to ``net``'s parameters and, when it requires one, ``inputs``).

    :param inputs: (rows, in_features), float32
    :param net: linear layers, each followed by at most one of :data:`CHUNKED_ACTIVATIONS` (:func:`mlp_layers`)
    :param chunk_rows: rows per block (about 1,024 keeps a block of 128-wide activations in a core's L2 cache)
    :return: (rows, out_features)
    """
    layers = mlp_layers(net)
    parameters = [tensor for linear, _ in layers for tensor in (linear.weight, linear.bias) if tensor is not None]
    return _ChunkedMLP.apply(inputs.contiguous(), layers, int(chunk_rows), *parameters)
