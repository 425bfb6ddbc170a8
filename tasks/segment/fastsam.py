"""FastSAM (ultralytics) masks turned into object-candidate labels."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.segment.config import SegmentConfig

F32 = NDArray[np.float32]


class FastSAMModel:
    """FastSAM loaded from ``config.fastsam_weights``; ultralytics is imported only here."""

    def __init__(self, config: SegmentConfig) -> None:
        weights = config.fastsam_weights
        if weights is None:
            raise ValueError("method 'fastsam' needs SegmentConfig.fastsam_weights (a FastSAM .pt)")
        if not weights.is_file():
            raise FileNotFoundError(f"FastSAM weights not found: {weights}")
        try:
            from ultralytics import FastSAM
        except ImportError as exc:
            raise ModuleNotFoundError(
                "method 'fastsam' needs the 'ultralytics' package (pip install ultralytics), "
                f"which is not importable here; weights: {weights}"
            ) from exc
        self._model: Any = FastSAM(str(weights))
        self._config = config

    def predict(self, rgb: NDArray[np.uint8]) -> tuple[F32, F32]:
        """Masks (N x H x W, values in [0, 1]) and their confidences (N)."""
        results = self._model(
            np.ascontiguousarray(rgb[..., ::-1]),  # ultralytics reads numpy images as BGR
            device="cpu",
            retina_masks=True,
            imgsz=self._config.fastsam_image_size,
            conf=self._config.fastsam_confidence,
            iou=self._config.fastsam_iou,
            verbose=False,
        )
        result = results[0]
        if result.masks is None:
            empty = np.zeros((0, *rgb.shape[:2]), dtype=np.float32)
            return empty, np.zeros(0, dtype=np.float32)
        masks = result.masks.data.cpu().numpy().astype(np.float32)
        confidences = result.boxes.conf.cpu().numpy().astype(np.float32)
        return masks, confidences


def masks_to_labels(
    masks: F32, confidences: F32, structure: NDArray[np.bool_], config: SegmentConfig
) -> NDArray[np.int32]:
    """Label image from soft masks shaped like ultralytics ``Results.masks.data``.

    Confident masks of plausible area that do not mostly lie on ``structure`` (supports, walls)
    are painted largest first, so smaller objects lying on or in front of larger ones keep their
    pixels; masks left with too few visible pixels are then dropped.
    """
    shape = structure.shape
    total = shape[0] * shape[1]
    labels = np.zeros(shape, dtype=np.int32)
    binary = [_to_shape(m, shape) for m, c in zip(masks, confidences, strict=True)
              if c >= config.fastsam_confidence]
    areas = [int(b.sum()) for b in binary]
    order = np.argsort(areas, kind="stable")[::-1]
    next_label = 1
    for index in order:
        mask, area = binary[index], areas[index]
        if area < config.min_segment_area_px or area > config.max_segment_area_fraction * total:
            continue
        if (mask & structure).sum() > config.max_structure_overlap * area:
            continue
        labels[mask] = next_label
        next_label += 1

    visible = np.bincount(labels.ravel(), minlength=next_label)
    keep = visible >= config.min_segment_area_px
    keep[0] = False
    remap = np.zeros(next_label, dtype=np.int32)
    remap[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    return remap[labels]


def _to_shape(mask: F32, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    if mask.shape == shape:
        return np.asarray(mask > 0.5)
    resized = cv2.resize(mask.astype(np.float32), (shape[1], shape[0]),
                         interpolation=cv2.INTER_LINEAR)
    return np.asarray(resized > 0.5)
