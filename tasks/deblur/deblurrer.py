"""Building a deblurrer from its config, and applying one to a batch of frames."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import torch
from torch.export.passes import move_to_device_pass

from tasks.deblur.classical import ClassicalDeblurrer
from tasks.deblur.config import DeblurConfig, LearnedConfig
from tasks.deblur.learned import NetworkDeblurrer
from tasks.deblur.network import DeblurNet
from tasks.torch_runtime import device as default_device


class Deblurrer(Protocol):
    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """uint8 HxWx3 RGB in, uint8 RGB of the same shape out."""
        ...


@runtime_checkable
class BatchDeblurrer(Protocol):
    def __call__(self, rgb: np.ndarray) -> np.ndarray: ...

    def batch(self, frames: list[np.ndarray]) -> list[np.ndarray]: ...


class IdentityDeblurrer:
    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        return rgb.copy()


def _network(
    config: LearnedConfig, learned_state: dict[str, torch.Tensor] | None, device: torch.device
) -> torch.nn.Module:
    """The inference module on `device`; exported programs are moved by a graph pass instead."""
    if config.exported_path is not None:
        if learned_state is not None:
            raise ValueError("learned_state and learned.exported_path both given")
        program = torch.export.load(config.exported_path)
        return move_to_device_pass(program, device).module()
    if learned_state is not None and config.weights_path is not None:
        raise ValueError("learned_state and learned.weights_path both given")
    if learned_state is None:
        if config.weights_path is None:
            raise ValueError("method 'learned' needs learned_state, weights_path or exported_path")
        learned_state = torch.load(config.weights_path, map_location="cpu", weights_only=True)
    return DeblurNet.from_state_dict(learned_state).to(device).eval()


def make_deblurrer(
    config: DeblurConfig, learned_state: dict[str, torch.Tensor] | None = None
) -> Deblurrer:
    if config.method == "none":
        return IdentityDeblurrer()
    if config.method == "classical":
        return ClassicalDeblurrer(config.classical)
    learned = config.learned
    device = torch.device(learned.device) if learned.device else default_device()
    return NetworkDeblurrer(_network(learned, learned_state, device), learned, device)


def deblur_batch(frames: list[np.ndarray], deblurrer: Deblurrer) -> list[np.ndarray]:
    if isinstance(deblurrer, BatchDeblurrer):
        return deblurrer.batch(frames)
    return [deblurrer(frame) for frame in frames]
