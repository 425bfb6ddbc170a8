"""uint8 RGB arrays -> batched tensors at the network's input size."""

from __future__ import annotations

import cv2
import numpy as np
import torch
from numpy.typing import NDArray

Image = NDArray[np.uint8]

# Eval-time geometry of the ImageNet recipe: resize the short side to 256, centre-crop 224.
EVAL_RESIZE_RATIO = 256 / 224


def _resize(image: Image, width: int, height: int) -> Image:
    shrinking = width * height < image.shape[0] * image.shape[1]
    interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    return np.asarray(cv2.resize(image, (width, height), interpolation=interpolation))


def resize_image(image: Image, size: int, train: bool) -> Image:
    """train: squash to size x size; eval: short side to size * 256 / 224, centre crop size."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected uint8 HxWx3 RGB, got {image.dtype} {image.shape}")
    if train:
        return _resize(image, size, size)
    h, w = image.shape[:2]
    short = max(size, round(size * EVAL_RESIZE_RATIO))
    scale = short / min(h, w)
    new_w, new_h = max(short, round(w * scale)), max(short, round(h * scale))
    resized = _resize(image, new_w, new_h)
    top, left = (new_h - size) // 2, (new_w - size) // 2
    return resized[top : top + size, left : left + size]


def resize_batch(images: list[Image], size: int, train: bool) -> torch.Tensor:
    """uint8 N x 3 x size x size (a quarter of the float tensor's memory)."""
    out = torch.empty((len(images), 3, size, size), dtype=torch.uint8)
    for i, image in enumerate(images):
        out[i] = torch.from_numpy(np.ascontiguousarray(resize_image(image, size, train))).permute(
            2, 0, 1
        )
    return out


def preprocess(images: list[Image], size: int, train: bool) -> torch.Tensor:
    """float32 N x 3 x size x size RGB in [0, 1]; the encoder applies its own normalisation."""
    return resize_batch(images, size, train).float().div_(255)
