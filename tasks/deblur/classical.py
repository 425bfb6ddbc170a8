"""Frame-rate classical deblur: unsharp masking guided by the blur score."""

from __future__ import annotations

import cv2
import numpy as np

from tasks.deblur.blur_score import blur_score
from tasks.deblur.config import ClassicalConfig


class ClassicalDeblurrer:
    def __init__(self, config: ClassicalConfig) -> None:
        self.config = config

    def amount(self, rgb: np.ndarray) -> float:
        shortfall = 1.0 - blur_score(rgb) / self.config.sharp_score
        return self.config.max_amount * min(max(shortfall, 0.0), 1.0)

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        amount = self.amount(rgb)
        if amount == 0.0:
            return rgb.copy()
        smooth = cv2.GaussianBlur(rgb, (0, 0), self.config.sigma)
        return cv2.addWeighted(rgb, 1.0 + amount, smooth, -amount, 0.0)
