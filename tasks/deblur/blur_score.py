"""Per-frame sharpness: variance of the Laplacian of the grayscale image at a fixed width."""

from __future__ import annotations

import cv2
import numpy as np

SCORE_WIDTH = 320


def blur_score(rgb: np.ndarray) -> float:
    """Higher is sharper.

    The uint8 HxWx3 RGB frame is converted to grayscale (ITU-R BT.601 weights), resized with area
    averaging to SCORE_WIDTH pixels wide (aspect kept; never upscaled), and filtered with the 3x3
    Laplacian [[0,1,0],[1,-4,1],[0,1,0]] in float32 on 0-255 intensities; the score is the
    population variance of that response over all pixels. The fixed width makes scores of frames
    from cameras of different resolutions comparable and the score cheap (about 1 ms a frame).
    """
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    height, width = gray.shape
    if width > SCORE_WIDTH:
        size = (SCORE_WIDTH, max(1, round(height * SCORE_WIDTH / width)))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
    laplacian = cv2.Laplacian(gray, cv2.CV_32F, ksize=1)
    return float(laplacian.var())


def select_sharpest(frames_scores: list[float], k: int) -> list[int]:
    """Indices of the k highest scores, sharpest first (ties keep frame order)."""
    order = sorted(range(len(frames_scores)), key=lambda i: -frames_scores[i])
    return order[: max(k, 0)]
