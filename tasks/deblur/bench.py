"""Deblur benchmark on 7-Scenes redkitchen frames: synthetic-blur PSNR, real-blur scores, speed."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from tasks.deblur.blur_score import blur_score, select_sharpest
from tasks.deblur.config import DeblurConfig, DeblurMethod
from tasks.deblur.deblurrer import Deblurrer, deblur_batch, make_deblurrer
from tasks.deblur.metrics import mean_psnr
from tasks.deblur.synthesis import degrade
from tasks.deblur.train import train_deblur_net
from tasks.torch_runtime import tune_malloc

SCENE = "sevenscenes-redkitchen"
METHODS: tuple[DeblurMethod, ...] = ("none", "classical", "learned")


def load_frames(data_root: Path, n_frames: int) -> list[np.ndarray]:
    """n_frames RGB frames spread evenly over the scene's recording."""
    paths = sorted((data_root / SCENE).glob("frame-*.color.jpg"))
    if not paths:
        raise FileNotFoundError(f"no frame-*.color.jpg under {data_root / SCENE}")
    picks = np.linspace(0, len(paths) - 1, min(n_frames, len(paths))).round().astype(int)
    frames = []
    for i in picks:
        bgr = cv2.imread(str(paths[i]), cv2.IMREAD_COLOR)
        if bgr is None:
            raise OSError(f"cannot decode {paths[i]}")
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    return frames


def frames_per_s(frames: list[np.ndarray], deblurrer: Deblurrer, min_s: float = 1.0) -> float:
    deblur_batch(frames[:1], deblurrer)
    done, started = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - started) < min_s or done == 0:
        deblur_batch(frames, deblurrer)
        done += len(frames)
    return done / elapsed


def bench_deblur(
    data_root: Path,
    n_frames: int = 60,
    seed: int = 0,
    learned_state: dict[str, torch.Tensor] | None = None,
    train_options: dict[str, Any] | None = None,
    progress: bool = False,
) -> dict[str, dict[str, float]]:
    """The sharpest half of the frames gives the synthetic set (every third frame, blurred with
    `degrade`, is evaluated; the rest train the network, with train_options, unless
    learned_state is given); the blurriest third gives the real-blur set, whose mean blur score
    is reported before/after.
    frames_per_s is measured on the full-size synthetic frames on this machine's default device.
    """
    tune_malloc()
    frames = load_frames(data_root, n_frames)
    ranked = select_sharpest([blur_score(f) for f in frames], len(frames))
    sharp = [frames[i] for i in ranked[: len(frames) // 2]]
    real_blurred = [frames[i] for i in ranked[-max(1, len(frames) // 3) :]]
    eval_sharp = sharp[::3]
    train_sharp = [f for i, f in enumerate(sharp) if i % 3]
    rng = np.random.default_rng(seed)
    synthetic = [degrade(f, rng) for f in eval_sharp]

    extra: dict[str, float] = {}
    if learned_state is None:
        options = train_options or {}
        trained = train_deblur_net(train_sharp, seed=seed, progress=progress, **options)
        learned_state = trained.state_dict
        extra = {"train_wall_s": trained.wall_s, "train_final_loss": trained.curve[-1]}

    results: dict[str, dict[str, float]] = {}
    for method in METHODS:
        deblurrer = make_deblurrer(DeblurConfig(method=method), learned_state)
        restored = deblur_batch(synthetic, deblurrer)
        real_restored = deblur_batch(real_blurred, deblurrer)
        results[method] = {
            "frames_per_s": frames_per_s(synthetic, deblurrer),
            "psnr_synthetic_before": mean_psnr(synthetic, eval_sharp),
            "psnr_synthetic_after": mean_psnr(restored, eval_sharp),
            "blur_score_before": float(np.mean([blur_score(f) for f in real_blurred])),
            "blur_score_after": float(np.mean([blur_score(f) for f in real_restored])),
        }
    results["learned"].update(extra)
    return results
