"""Blurred/sharp training pairs synthesised from sharp frames: linear motion blur, noise, JPEG."""

from __future__ import annotations

import cv2
import numpy as np

MIN_KERNEL_PX = 3
MAX_KERNEL_PX = 15
_SUPERSAMPLE = 8


def motion_kernel(length: float, angle_rad: float) -> np.ndarray:
    """Normalised, anti-aliased line kernel of `length` px at `angle_rad`, centred on its middle."""
    size = int(np.ceil(length)) | 1
    big = size * _SUPERSAMPLE
    canvas = np.zeros((big, big), np.float32)
    centre = (big - 1) / 2.0
    half = (length - 1) / 2.0 * _SUPERSAMPLE
    dx, dy = half * np.cos(angle_rad), half * np.sin(angle_rad)
    shift = 4
    scale = 1 << shift
    start = (round((centre - dx) * scale), round((centre - dy) * scale))
    end = (round((centre + dx) * scale), round((centre + dy) * scale))
    cv2.line(canvas, start, end, 1.0, thickness=_SUPERSAMPLE, lineType=cv2.LINE_AA, shift=shift)
    kernel = cv2.resize(canvas, (size, size), interpolation=cv2.INTER_AREA)
    # A line is point-symmetric about its middle; the anti-aliased raster is not quite (it bleeds
    # a little further down/right), which shifts the blurred image against the sharp one. Averaging
    # with the 180-degree rotation puts the centroid exactly on the centre pixel.
    kernel = kernel + kernel[::-1, ::-1]
    return np.asarray(kernel / kernel.sum(), np.float32)


def degrade(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random motion blur (3-15 px, any angle), Gaussian sensor noise and JPEG re-encoding."""
    length = rng.uniform(MIN_KERNEL_PX, MAX_KERNEL_PX)
    kernel = motion_kernel(length, rng.uniform(0.0, np.pi))
    blurred = np.asarray(
        cv2.filter2D(rgb.astype(np.float32), -1, kernel, borderType=cv2.BORDER_REFLECT), np.float32
    )
    blurred += np.float32(rng.uniform(0.5, 3.0)) * rng.standard_normal(rgb.shape, np.float32)
    noisy = np.clip(np.rint(blurred), 0, 255).astype(np.uint8)
    quality = int(rng.integers(70, 96))
    bgr = cv2.cvtColor(noisy, cv2.COLOR_RGB2BGR)
    ok, encoded = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    decoded = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    if decoded is None:
        raise RuntimeError("JPEG decoding failed")
    return cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)


def synthesize_pairs(
    sharp: list[np.ndarray], n: int, patch: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """(blurred, sharp) uint8 arrays of shape n x patch x patch x 3 from random crops of `sharp`.

    Each crop is degraded with a margin of MAX_KERNEL_PX around it that is cut away afterwards, so
    the blur near the patch border comes from real image content, not from padding.
    """
    rng = np.random.default_rng(seed)
    margin = MAX_KERNEL_PX
    blurred = np.empty((n, patch, patch, 3), np.uint8)
    targets = np.empty((n, patch, patch, 3), np.uint8)
    for i in range(n):
        frame = sharp[int(rng.integers(len(sharp)))]
        height, width = frame.shape[:2]
        if height < patch + 2 * margin or width < patch + 2 * margin:
            raise ValueError(f"frame {width}x{height} is too small for {patch} px patches")
        y = int(rng.integers(height - patch - 2 * margin + 1))
        x = int(rng.integers(width - patch - 2 * margin + 1))
        window = frame[y : y + patch + 2 * margin, x : x + patch + 2 * margin]
        blurred[i] = degrade(window, rng)[margin:-margin, margin:-margin]
        targets[i] = window[margin:-margin, margin:-margin]
    return blurred, targets
