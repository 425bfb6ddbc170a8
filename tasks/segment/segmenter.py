"""Entry points: segment one frame into object candidates with the configured method."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.segment.clustering import GeometricSegments, Labels, segment_geometry
from tasks.segment.config import SegmentConfig
from tasks.segment.fastsam import FastSAMModel, masks_to_labels
from tasks.segment.geometry import Intrinsics, prepare_frame
from tasks.segment.support_planes import up_in_camera


class Segmenter:
    """Built once per run (loads FastSAM weights when configured), then called per frame."""

    def __init__(self, config: SegmentConfig) -> None:
        self.config = config
        self._fastsam = FastSAMModel(config) if config.method == "fastsam" else None

    def __call__(
        self,
        rgb: NDArray[np.uint8],
        depth_m: NDArray[np.float32],
        intrinsics: Intrinsics,
        camera_to_world: NDArray[np.float64] | None = None,
    ) -> Labels:
        """int32 labels at the input resolution: 0 = not an object candidate, 1..N = segments."""
        geometric = self._geometry(rgb, depth_m, intrinsics, camera_to_world)
        if self._fastsam is None:
            return _upsample(geometric.labels, depth_m.shape)
        structure = _upsample(geometric.structure.astype(np.int32), depth_m.shape).astype(bool)
        masks, confidences = self._fastsam.predict(rgb)
        return masks_to_labels(masks, confidences, structure, self.config)

    def _geometry(
        self,
        rgb: NDArray[np.uint8],
        depth_m: NDArray[np.float32],
        intrinsics: Intrinsics,
        camera_to_world: NDArray[np.float64] | None,
    ) -> GeometricSegments:
        frame = prepare_frame(rgb, np.asarray(depth_m, dtype=np.float32), intrinsics, self.config)
        up = up_in_camera(frame, camera_to_world, self.config)
        return segment_geometry(frame, up, self.config)


def segment_frame(
    rgb: NDArray[np.uint8],
    depth_m: NDArray[np.float32],
    intrinsics: Intrinsics,
    config: SegmentConfig,
    camera_to_world: NDArray[np.float64] | None = None,
) -> Labels:
    """One-off segmentation; build a :class:`Segmenter` to segment many frames."""
    return Segmenter(config)(rgb, depth_m, intrinsics, camera_to_world)


def _upsample(labels: Labels, shape: tuple[int, ...]) -> Labels:
    """Nearest upsampling back to ``shape``; rows/columns cut off by the downscale copy the edge."""
    scale = shape[0] // labels.shape[0]
    size = (labels.shape[1] * scale, labels.shape[0] * scale)
    full = np.asarray(cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST), dtype=np.int32)
    pad = ((0, shape[0] - full.shape[0]), (0, shape[1] - full.shape[1]))
    return np.pad(full, pad, mode="edge") if pad[0][1] or pad[1][1] else full
