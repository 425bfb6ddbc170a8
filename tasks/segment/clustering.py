"""Object candidates from geometry: clusters standing off the supports, flat items lying on them."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.segment.config import SegmentConfig
from tasks.segment.geometry import F32, Mask, WorkingFrame, boundary_mask, label_extents
from tasks.segment.support_planes import support_regions

Labels = NDArray[np.int32]
_GROW_STEPS = 2


@dataclass(frozen=True)
class GeometricSegments:
    """Working-resolution labels (0 = none) and the structure (supports, walls, furniture)."""

    labels: Labels
    structure: Mask


def segment_geometry(frame: WorkingFrame, up: F32, config: SegmentConfig) -> GeometricSegments:
    supports, support_count = support_regions(frame, up, config)
    on_support = supports > 0
    edges = boundary_mask(frame, config)

    cuts = {"depth": edges.depth, "geometric": edges.geometric, "any": edges.any}[
        config.raised_edges
    ]
    raised_count, raised, raised_stats = _components(frame.valid & ~on_support & ~cuts)
    flat_mask = _off_colour(frame, up, supports, support_count, config) & ~edges.geometric
    flat_count, flat, flat_stats = _components(flat_mask)
    clusters = np.where(flat > 0, flat + raised_count, raised).astype(np.int32)
    count = raised_count + flat_count
    stats = np.concatenate([raised_stats, flat_stats[1:]])

    area = stats[:, cv2.CC_STAT_AREA]
    longer_side = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT])
    thickness = area / np.maximum(longer_side, 1)
    extent = label_extents(clusters, count, frame)
    too_big = (area > config.max_segment_area_fraction * clusters.size) | (
        extent > config.max_object_size_m
    )
    keep = (
        (area * frame.scale**2 >= config.min_segment_area_px)
        & (thickness * frame.scale >= config.min_thickness_px)
        & (extent >= config.min_object_size_m)
        & ~too_big
    )
    keep[0] = too_big[0] = False

    labels = np.where(keep[clusters], clusters, 0).astype(np.int32)
    structure = (on_support & (labels == 0)) | too_big[clusters]
    labels = _grow(labels, frame.valid & ~structure)
    return GeometricSegments(_relabel(labels), structure)


def _components(mask: Mask) -> tuple[int, Labels, NDArray[np.int32]]:
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        mask.astype(np.uint8), connectivity=4
    )
    return count - 1, labels.astype(np.int32), stats.astype(np.int32)


def _off_colour(
    frame: WorkingFrame, up: F32, supports: Labels, support_count: int, config: SegmentConfig
) -> Mask:
    """Support pixels whose colour is far from their support's median colour; supports further
    below the camera than ``flat_max_drop_m`` (the floor under a robot's camera) are skipped, as
    floor patterns are not objects."""
    limit_sq = np.float32(config.flat_colour_distance**2)
    off: Mask = np.zeros(supports.shape, dtype=bool)
    for piece in range(1, support_count + 1):
        rows, cols = np.nonzero(supports == piece)
        if -float(np.median(frame.points[rows, cols] @ up)) > config.flat_max_drop_m:
            continue
        colours = frame.lab[rows, cols]
        diff = colours - np.median(colours, axis=0).astype(np.float32)
        far = np.einsum("ij,ij->i", diff, diff) > limit_sq
        off[rows[far], cols[far]] = True
    # Closing fills the print on magazines and covers, whose ink may match the support's colour.
    closed = cv2.morphologyEx(off.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    return closed.astype(bool) & (supports > 0)


def _grow(labels: Labels, allowed: Mask) -> Labels:
    """Give boundary pixels back to a neighbouring segment (the highest label wins ties)."""
    kernel = np.ones((3, 3), np.uint8)
    grown = labels
    for _ in range(_GROW_STEPS):
        dilated = cv2.dilate(grown.astype(np.float32), kernel).astype(np.int32)
        grown = np.where((grown == 0) & allowed, dilated, grown)
    return grown


def _relabel(labels: Labels) -> Labels:
    present = np.flatnonzero(np.bincount(labels.ravel())[1:]) + 1
    remap = np.zeros(int(labels.max()) + 1, dtype=np.int32)
    remap[present] = np.arange(1, len(present) + 1, dtype=np.int32)
    return remap[labels]
