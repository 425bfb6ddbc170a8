"""Image-quality numbers used to train and benchmark deblurring."""

from __future__ import annotations

import numpy as np


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """Peak signal-to-noise ratio in dB of uint8 images (peak 255), capped at 100 dB."""
    error = np.mean((image.astype(np.float64) - reference.astype(np.float64)) ** 2)
    return 100.0 if error == 0 else float(min(100.0, 10.0 * np.log10(255.0**2 / error)))


def mean_psnr(
    images: list[np.ndarray] | np.ndarray, references: list[np.ndarray] | np.ndarray
) -> float:
    return float(np.mean([psnr(a, b) for a, b in zip(images, references, strict=True)]))
