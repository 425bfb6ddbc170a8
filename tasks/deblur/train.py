"""Training DeblurNet on blurred/sharp pairs synthesised from the sharpest frames of the logs."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from tasks.deblur.config import LearnedConfig
from tasks.deblur.learned import NetworkDeblurrer
from tasks.deblur.metrics import mean_psnr
from tasks.deblur.network import DeblurNet
from tasks.deblur.synthesis import MAX_KERNEL_PX, MIN_KERNEL_PX, synthesize_pairs
from tasks.torch_runtime import device as default_device
from tasks.torch_runtime import tune_malloc


@dataclass
class DeblurTrainResult:
    state_dict: dict[str, torch.Tensor]
    config: dict[str, Any]
    curve: list[float]
    psnr_before: float
    psnr_after: float
    wall_s: float
    seed: int


@contextmanager
def _deterministic() -> Iterator[None]:
    previous = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(previous)


def _to_tensor(images: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(images).to(device).permute(0, 3, 1, 2).float().div_(255.0)


def _split(frames: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Every fifth frame is held out for evaluation (all frames are used when fewer than five)."""
    if len(frames) < 5:
        return frames, frames
    held = set(range(0, len(frames), 5))
    train = [f for i, f in enumerate(frames) if i not in held]
    return train, [frames[i] for i in sorted(held)]


def train_deblur_net(
    sharp_frames: list[np.ndarray],
    seed: int = 0,
    epochs: int = 3,
    pairs: int = 2048,
    patch: int = 64,
    batch_size: int = 16,
    lr: float = 2e-3,
    width: int = 32,
    blocks: int = 4,
    eval_pairs: int = 128,
    device: torch.device | str | None = None,
    progress: bool = False,
) -> DeblurTrainResult:
    """Trains with a mean-squared-error loss and Adam under cosine decay; an epoch is one pass over
    the pairs.

    MSE rather than L1: the restoration residual is small next to the sensor noise and JPEG error,
    so the sign-only L1 gradient is dominated by noise in flat regions and the net stays at the
    identity; MSE weights the large errors at blurred edges, which is where deblurring gains (and
    where PSNR, itself an MSE measure, is decided).
    """
    started = time.perf_counter()
    tune_malloc()
    target = torch.device(device) if device is not None else default_device()
    train_frames, eval_frames = _split(sharp_frames)
    blurred, sharp = synthesize_pairs(train_frames, pairs, patch, seed)
    eval_blurred, eval_sharp = synthesize_pairs(eval_frames, eval_pairs, patch, seed + 1)
    inputs, targets = _to_tensor(blurred, target), _to_tensor(sharp, target)

    with _deterministic():
        torch.manual_seed(seed)
        net = DeblurNet(width=width, blocks=blocks).to(target)
        steps_per_epoch = pairs // batch_size
        optimiser = torch.optim.Adam(net.parameters(), lr=lr)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, epochs * steps_per_epoch)
        order_rng = torch.Generator().manual_seed(seed)
        curve: list[float] = []
        for _ in tqdm(range(epochs), desc="deblur epochs", disable=not progress):
            order = torch.randperm(pairs, generator=order_rng).to(target)
            total = 0.0
            for step in range(steps_per_epoch):
                index = order[step * batch_size : (step + 1) * batch_size]
                loss = F.mse_loss(net(inputs[index]), targets[index])
                optimiser.zero_grad(set_to_none=True)
                loss.backward()  # type: ignore[no-untyped-call]
                optimiser.step()
                schedule.step()
                total += loss.item()
            curve.append(total / steps_per_epoch)

    state = {key: value.detach().cpu().clone() for key, value in net.state_dict().items()}
    evaluator = NetworkDeblurrer(net.eval(), LearnedConfig(batch_size=64), target)
    restored = evaluator.batch(list(eval_blurred))
    config = {
        "arch": "DeblurNet",
        "width": width,
        "blocks": blocks,
        "epochs": epochs,
        "pairs": pairs,
        "patch": patch,
        "batch_size": batch_size,
        "lr": lr,
        "loss": "mse",
        "kernel_px": [MIN_KERNEL_PX, MAX_KERNEL_PX],
        "train_frames": len(train_frames),
        "eval_frames": len(eval_frames),
        "torch": torch.__version__,
    }
    return DeblurTrainResult(
        state_dict=state,
        config=config,
        curve=curve,
        psnr_before=mean_psnr(eval_blurred, eval_sharp),
        psnr_after=mean_psnr(restored, eval_sharp),
        wall_s=time.perf_counter() - started,
        seed=seed,
    )
