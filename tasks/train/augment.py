"""Train-time photometric augmentation (kornia; its randomness comes from the torch RNG)."""

from __future__ import annotations

import math

import kornia.augmentation as K
from torch import nn

from tasks.train.config import AugmentConfig


def build_augment(cfg: AugmentConfig) -> nn.Sequential:
    """Colour jitter, grayscale, Gaussian blur on float RGB in [0, 1], each view independently."""
    radius = math.ceil(3 * cfg.blur_sigma[1])
    return nn.Sequential(
        K.ColorJitter(cfg.brightness, cfg.contrast, cfg.saturation, cfg.hue, p=cfg.jitter_p),
        K.RandomGrayscale(p=cfg.grayscale_p),
        K.RandomGaussianBlur((2 * radius + 1,) * 2, cfg.blur_sigma, p=cfg.blur_p),
    )
