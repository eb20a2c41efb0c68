"""Value normalization: running statistics of the value targets, one per value output (MAPPO's ValueNorm)."""

import torch as th
from torch import nn


class ValueNormalizer(nn.Module):
    """
    The running mean and variance of the value targets (the returns), one pair per value output, as MAPPO's
    ``ValueNorm`` and rl_games' ``normalize_value`` keep them: the value networks predict normalized values, the
    policy's values are in the reward's units (:meth:`denormalize`), and the value loss is the squared error divided
    by the running standard deviation, which equals MAPPO's ``(v_normalized - normalize(G))^2``.

    The statistics are the exact mean and variance of every target seen so far (Chan et al.'s parallel update, in
    float64), kept as buffers: they are saved with the policy's parameters and restored with them. Before the first
    update they are the identity (mean 0, variance 1).

    :param n_outputs: number of value outputs (1 for ``critic="single"``, one per agent otherwise)
    :param epsilon: added to the variance before its square root (as SB3's ``RunningMeanStd`` in ``VecNormalize``)
    """

    mean: th.Tensor
    var: th.Tensor
    count: th.Tensor

    def __init__(self, n_outputs: int, epsilon: float = 1e-8):
        super().__init__()
        self.epsilon = float(epsilon)
        self.register_buffer("mean", th.zeros(n_outputs, dtype=th.float64))
        self.register_buffer("var", th.ones(n_outputs, dtype=th.float64))
        self.register_buffer("count", th.zeros(n_outputs, dtype=th.float64))

    @property
    def std(self) -> th.Tensor:
        """The standard deviation of each output's targets, float32, shape (n_outputs,)."""
        return th.sqrt(self.var + self.epsilon).float()

    @th.no_grad()
    def update(self, targets: th.Tensor, mask: th.Tensor | None = None) -> None:
        """
        Add a batch of targets to the statistics.

        :param targets: shape (batch, n_outputs), in the reward's units
        :param mask: shape (batch, n_outputs), 1 where the target counts (its agent was alive), None for all
        """
        targets = targets.to(th.float64)
        weights = th.ones_like(targets) if mask is None else mask.to(th.float64)
        batch_count = weights.sum(dim=0)
        seen = batch_count > 0
        batch_mean = (targets * weights).sum(dim=0) / batch_count.clamp(min=1.0)
        batch_var = (((targets - batch_mean) ** 2) * weights).sum(dim=0) / batch_count.clamp(min=1.0)
        total = self.count + batch_count
        divisor = total.clamp(min=1.0)
        delta = batch_mean - self.mean
        mean = self.mean + delta * batch_count / divisor
        squares = self.var * self.count + batch_var * batch_count + delta**2 * self.count * batch_count / divisor
        var = squares / divisor
        self.mean.copy_(th.where(seen, mean, self.mean))
        self.var.copy_(th.where(seen, var, self.var))
        self.count.copy_(total)

    def normalize(self, values: th.Tensor) -> th.Tensor:
        """Values in the reward's units to normalized values (float32)."""
        return (values - self.mean.float()) / self.std

    def denormalize(self, values: th.Tensor) -> th.Tensor:
        """Normalized values to the reward's units (float32)."""
        return values * self.std + self.mean.float()

    def extra_repr(self) -> str:
        return f"n_outputs={self.mean.numel()}, epsilon={self.epsilon}"


__all__ = ["ValueNormalizer"]
