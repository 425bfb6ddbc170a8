"""BatchNorm whose statistics span the global batch of every rank, on any process-group backend.

Under DistributedDataParallel each rank sees a slice of the batch; the trainable stage and the
SimSiam heads normalise over the batch, so without synchronisation N ranks would train on
N small-batch statistics instead of the single-process ones. torch.nn.SyncBatchNorm refuses CPU
tensors (gloo), so this layer all-reduces the batch sums itself and lets autograd carry the
reduction backwards: one implementation for nccl and gloo.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm


class _AllReduceSum(torch.autograd.Function):
    """Sum over ranks; its gradient is the sum over ranks of the incoming gradients."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> torch.Tensor:
        out = x.clone()
        dist.all_reduce(out)
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> torch.Tensor:
        out = grad.contiguous().clone()
        dist.all_reduce(out)
        return out


def _all_reduce_sum(x: torch.Tensor) -> torch.Tensor:
    out: torch.Tensor = _AllReduceSum.apply(x)  # type: ignore[no-untyped-call]
    return out


class GlobalBatchNorm(_BatchNorm):
    """Training-mode statistics over all ranks' rows while `synced`; otherwise plain BatchNorm
    (evaluation, or a step in which every rank holds the whole batch). Same parameters, buffers
    and state-dict keys as the BatchNorm layer it replaces."""

    synced: bool = True

    def _check_input_dim(self, input: torch.Tensor) -> None:
        if input.dim() < 2:
            raise ValueError(f"expected at least 2D input (got {input.dim()}D input)")

    @classmethod
    def like(cls, bn: _BatchNorm) -> GlobalBatchNorm:
        out = cls(bn.num_features, bn.eps, bn.momentum, bn.affine, bn.track_running_stats)
        if bn.affine:
            out.weight, out.bias = bn.weight, bn.bias
        out.running_mean, out.running_var = bn.running_mean, bn.running_var
        out.num_batches_tracked = bn.num_batches_tracked
        out.train(bn.training)
        return out

    def forward(self, input: torch.Tensor) -> torch.Tensor:
        if not (self.training and self.synced):
            return super().forward(input)
        self._check_input_dim(input)
        dims = [0, *range(2, input.dim())]
        shape = [1, -1] + [1] * (input.dim() - 2)
        x = input.float()
        local_count = x.new_tensor([x.numel() // x.shape[1]])
        sums = _all_reduce_sum(torch.cat([x.sum(dims), local_count]))
        count = sums[-1]
        mean = sums[:-1] / count
        centred = x - mean.view(shape)
        var = _all_reduce_sum(centred.square().sum(dims)) / count
        y = centred * torch.rsqrt(var + self.eps).view(shape)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        if self.track_running_stats:
            self._update_running_stats(mean.detach(), var.detach(), count)
        return y.to(input.dtype)

    @torch.no_grad()
    def _update_running_stats(
        self, mean: torch.Tensor, var: torch.Tensor, count: torch.Tensor
    ) -> None:
        assert self.running_mean is not None and self.running_var is not None
        assert self.num_batches_tracked is not None
        self.num_batches_tracked.add_(1)
        factor = 1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum
        unbiased = var * (count / (count - 1))
        self.running_mean.mul_(1 - factor).add_(mean, alpha=factor)
        self.running_var.mul_(1 - factor).add_(unbiased, alpha=factor)


def globalise_batchnorm(model: nn.Module, parts: Iterable[nn.Module]) -> list[GlobalBatchNorm]:
    """Replace, inside `model`, every BatchNorm layer of `parts` by a GlobalBatchNorm sharing its
    parameters and statistics; returns the new layers."""
    targets = {id(m) for part in parts for m in part.modules() if isinstance(m, _BatchNorm)}
    replaced: list[GlobalBatchNorm] = []
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if id(child) in targets and isinstance(child, _BatchNorm):
                layer = GlobalBatchNorm.like(child)
                parent.add_module(name, layer)
                replaced.append(layer)
    return replaced
