"""DeblurNet: a small residual CNN working at half resolution (pixel unshuffle)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class ResBlock(nn.Module):
    def __init__(self, width: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(width, width, 3, padding=1)
        self.conv2 = nn.Conv2d(width, width, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = x + self.conv2(F.relu(self.conv1(x)))
        return out


class DeblurNet(nn.Module):
    """Predicts a residual added to the blurred input; Bx3xHxW in [0, 1] in and out.

    Working on 2x2 pixel-unshuffled input quadruples the receptive field per layer for the cost,
    so a few blocks span the 15 px blur kernels the training data uses. The head sees the input
    centred on zero, so its ReLUs start out balanced whatever the frame's brightness.
    """

    def __init__(self, width: int = 32, blocks: int = 4) -> None:
        super().__init__()
        self.head = nn.Conv2d(12, width, 3, padding=1)
        self.body = nn.Sequential(*(ResBlock(width) for _ in range(blocks)))
        self.tail = nn.Conv2d(width, 12, 3, padding=1)
        for parameter in self.tail.parameters():
            nn.init.zeros_(parameter)

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> DeblurNet:
        """Rebuild the architecture from the tensor shapes, then load the weights."""
        width = state["head.weight"].shape[0]
        blocks = len({key.split(".")[1] for key in state if key.startswith("body.")})
        net = cls(width=width, blocks=blocks)
        net.load_state_dict(state)
        return net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        height, width = x.shape[-2:]
        padded = F.pad(x, (0, width % 2, 0, height % 2), mode="replicate")
        centred = F.pixel_unshuffle(padded - 0.5, 2)
        features = self.body(F.relu(self.head(centred)))
        residual = F.pixel_shuffle(self.tail(features), 2)
        return (padded + residual)[..., :height, :width]
