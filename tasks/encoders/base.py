"""The encoder contract shared by every backbone: normalise, frozen stages, last stage, pooling."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Literal

import torch
from torch import nn

BackboneName = Literal["efficientnet_lite0", "resnet18", "resnet50"]
BACKBONES: tuple[BackboneName, ...] = ("efficientnet_lite0", "resnet18", "resnet50")

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
# EfficientNet-Lite was trained on (rgb - 127) / 128; expressed on [0, 1] inputs.
LITE_MEAN = (127 / 255,) * 3
LITE_STD = (128 / 255,) * 3


class Encoder(nn.Module, ABC):
    """Backbone whose forward maps RGB in [0, 1] (N x 3 x H x W) to the pooled feature (N x D).

    Normalisation is part of the module so callers cannot pair a backbone with the wrong one.
    Only `last_stage()` is trainable: the frozen stages have requires_grad False and stay in
    eval mode whatever `train()` is asked, so their BatchNorm statistics never drift.
    """

    name: BackboneName
    feature_dim: int
    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, mean: tuple[float, ...], std: tuple[float, ...]) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    @abstractmethod
    def feature_map(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised input -> last feature map (N x D x h x w)."""

    @abstractmethod
    def frozen_map(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised input -> the frozen stages' output, the input of `last_stage()`."""

    @abstractmethod
    def last_stage_map(self, h: torch.Tensor) -> torch.Tensor:
        """`frozen_map` output -> last feature map.

        feature_map(x) == last_stage_map(frozen_map(x)).
        """

    @abstractmethod
    def last_stage(self) -> nn.Module:
        """The part that fine-tuning trains."""

    @abstractmethod
    def frozen_stages(self) -> list[nn.Module]:
        """Everything before the last stage, in order."""

    def freeze(self) -> None:
        for stage in self.frozen_stages():
            stage.requires_grad_(False)
        self.train(self.training)

    def train(self, mode: bool = True) -> Encoder:
        super().train(mode)
        for stage in self.frozen_stages():
            stage.train(False)
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean) / self.std
        return self.feature_map(x).mean(dim=(2, 3))

    def frozen_forward(self, x: torch.Tensor) -> torch.Tensor:
        """RGB in [0, 1] -> the frozen stages' feature map (what a feature cache stores)."""
        return self.frozen_map((x - self.mean) / self.std)

    def forward_from_frozen(self, h: torch.Tensor) -> torch.Tensor:
        """`frozen_forward` output -> pooled feature.

        forward(x) == forward_from_frozen(frozen_forward(x)).
        """
        return self.last_stage_map(h).mean(dim=(2, 3))
