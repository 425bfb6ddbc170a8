"""Gravity and the horizontal surfaces objects stand on (floor, tables, counters, shelves)."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.segment.config import SegmentConfig
from tasks.segment.geometry import F32, Mask, WorkingFrame, dot3, label_extents

_CAMERA_UP_GUESS = np.array([0.0, -1.0, 0.0], dtype=np.float32)  # optical frame: y points down


def up_in_camera(
    frame: WorkingFrame, camera_to_world: NDArray[np.float64] | None, config: SegmentConfig
) -> F32:
    """Unit up vector in the camera frame, from the pose when the world is z-up, else from depth."""
    if camera_to_world is not None and config.world_z_up:
        up = np.asarray(camera_to_world, dtype=np.float32)[2, :3]
        return (up / np.linalg.norm(up)).astype(np.float32)
    return _dominant_up(frame)


def _dominant_up(frame: WorkingFrame) -> F32:
    """Mean normal of the surfaces facing roughly up, refined with a narrowing cone."""
    normals = frame.normals[:, frame.has_normal].T
    up = _CAMERA_UP_GUESS
    for cone_deg in (50.0, 30.0, 15.0):
        near = normals[normals @ up > np.cos(np.deg2rad(cone_deg))]
        if len(near) < 50:
            break
        mean = near.sum(axis=0)
        up = (mean / np.linalg.norm(mean)).astype(np.float32)
    return up


def support_regions(
    frame: WorkingFrame, up: F32, config: SegmentConfig
) -> tuple[NDArray[np.int32], int]:
    """Label image of support-surface pieces (0 = none) and their count.

    Supports are peaks of the height histogram of upward-facing pixels; pieces of a peak smaller
    than ``min_support_size_m`` are object tops and are left out.
    """
    height = dot3(frame.points, up)
    up_dot = dot3(frame.normals, up)
    facing_up = frame.has_normal & (up_dot > np.cos(np.deg2rad(config.horizontal_deg)))
    loose = ~frame.has_normal | (up_dot > np.cos(np.deg2rad(min(2 * config.horizontal_deg, 80))))
    # Right on a plane a bent normal is tolerated (smoothing bends normals next to objects), but
    # not a vertical one: that is an object's side or a wall crossing the plane's height.
    not_vertical = ~frame.has_normal | (up_dot > np.cos(np.deg2rad(70.0)))
    candidates = height[facing_up]
    support: Mask = np.zeros(frame.depth.shape, dtype=bool)
    min_count = config.min_plane_fraction * max(int(frame.valid.sum()), 1)
    if candidates.size < min_count:
        return np.zeros(frame.depth.shape, dtype=np.int32), 0

    tol = config.plane_distance_m
    bin_width = tol / 2
    lo = float(candidates.min())
    bins = int((float(candidates.max()) - lo) / bin_width) + 1
    counts = np.bincount(((candidates - lo) / bin_width).astype(np.int64), minlength=bins)
    hist = np.convolve(counts, np.ones(3), mode="same")
    for _ in range(config.max_planes):
        peak = int(np.argmax(hist))
        if hist[peak] < min_count:
            break
        centre = lo + (peak + 0.5) * bin_width
        near = candidates[np.abs(candidates - centre) < tol]
        plane_height = float(np.median(near)) if near.size else centre
        offset = np.abs(height - plane_height)
        support |= frame.valid & (offset < tol) & (loose | ((offset < tol / 2) & not_vertical))
        clear = int(np.ceil(2 * tol / bin_width))
        hist[max(peak - clear, 0) : peak + clear + 1] = 0

    count, raw_pieces = cv2.connectedComponents(support.astype(np.uint8), connectivity=8)
    pieces = np.asarray(raw_pieces, dtype=np.int32)
    large = label_extents(pieces, count - 1, frame) >= config.min_support_size_m
    large[0] = False
    keep = np.flatnonzero(large)
    remap = np.zeros(count, dtype=np.int32)
    remap[keep] = np.arange(1, len(keep) + 1, dtype=np.int32)
    return remap[pieces], len(keep)
