"""What a training run hands back to the model registry."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from tasks.train.config import TrainConfig
from tasks.train.data import InstanceId


@dataclass(frozen=True)
class EpochLosses:
    """Means over the epoch's batches; domain is None without DANN."""

    epoch: int
    lr: float
    total: float
    sim: float
    ce: float
    domain: float | None
    reversal_weight: float | None


@dataclass(frozen=True)
class TrainResult:
    """state_dict keys: encoder.* (the whole backbone), projector.*, predictor.*, classifier.*,
    and domain_head.* for DANN. Saved with `save`, it loads back with load_trained_encoder."""

    state_dict: dict[str, torch.Tensor]
    curve: list[EpochLosses]
    wall_s: float
    config: TrainConfig
    n_params_trained: int
    class_ids: list[InstanceId]
    eval_size: int
    images_per_s: float
    device: str
    amp: bool
    feature_cache_bytes: int = 0
    """Size of the cached frozen feature maps (0 when the run augmented every step)."""
    feature_cache_s: float = 0.0
    """Seconds spent building that cache (part of wall_s, not of images_per_s)."""
    feature_cache_bf16: bool = False
    """Whether the frozen stages ran in bfloat16 while the cache was built."""

    def save(self, path: Path) -> None:
        torch.save(self.state_dict, path)
