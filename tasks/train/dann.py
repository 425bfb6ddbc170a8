"""Domain-adversarial branch: gradient reversal and its ramped weight."""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn


class _ReverseGrad(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, weight: float) -> torch.Tensor:
        ctx.weight = weight
        return x.view_as(x)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        return -ctx.weight * grad, None


def reverse_grad(x: torch.Tensor, weight: float) -> torch.Tensor:
    """Identity forward; multiplies the gradient by -weight backward."""
    out: torch.Tensor = _ReverseGrad.apply(x, weight)  # type: ignore[no-untyped-call]
    return out


def reversal_weight(progress: float, gamma: float = 10.0) -> float:
    """lambda(p) = 2 / (1 + exp(-gamma p)) - 1: 0 at the start, about 1 at the end."""
    return 2.0 / (1.0 + math.exp(-gamma * progress)) - 1.0


def domain_head(feature_dim: int) -> nn.Linear:
    """Robot (0) vs photo (1) from the backbone feature."""
    return nn.Linear(feature_dim, 2)
