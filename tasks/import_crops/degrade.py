"""Turn a sharp object view into something that looks like a crop from a moving robot camera."""

from __future__ import annotations

import io

import cv2
import numpy as np
from PIL import Image


def _motion_kernel(rng: np.random.Generator) -> np.ndarray:
    length = int(rng.integers(3, 10))
    angle = rng.uniform(0.0, np.pi)
    kernel = np.zeros((length, length), np.float32)
    c = (length - 1) / 2
    dx, dy = np.cos(angle) * c, np.sin(angle) * c
    p0 = (round(c - dx), round(c - dy))
    p1 = (round(c + dx), round(c + dy))
    cv2.line(kernel, p0, p1, 1.0, thickness=1)
    total = float(kernel.sum())
    return kernel / total


def degrade_like_robot(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Small, motion-blurred, noisy, badly exposed, low-quality-JPEG version of ``rgb``."""
    side = int(rng.integers(60, 121))
    h, w = rgb.shape[:2]
    scale = side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA).astype(np.float32)
    blurred = cv2.filter2D(small, -1, _motion_kernel(rng), borderType=cv2.BORDER_REFLECT)
    exposure = rng.uniform(0.6, 1.4)
    white_balance = rng.uniform(0.85, 1.15, 3).astype(np.float32)
    lit = blurred * exposure * white_balance
    noisy = lit + rng.normal(0.0, rng.uniform(2.0, 8.0), lit.shape).astype(np.float32)
    degraded = np.clip(noisy, 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(degraded).save(buf, format="JPEG", quality=int(rng.integers(20, 50)))
    return np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))
