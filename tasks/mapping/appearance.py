"""Colour histograms of map instances, from the frames the map was built from.

Each instance voxel's surface point is projected into a sample of the frames; where the measured
depth agrees with the point's depth (the surface is in view, not hidden) the pixel's colour
counts for the voxel's instance.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from tasks.frame_codec import Frame

I32 = NDArray[np.int32]
F32 = NDArray[np.float32]
BINS = 4  # per RGB channel: 64-bin histograms
MIN_PIXELS = 20  # coloured pixels an instance needs for a histogram


def sample_indices(n: int, max_frames: int) -> NDArray[np.int64]:
    """Up to ``max_frames`` evenly spread row indices of ``n`` frames."""
    if n <= max_frames:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.linspace(0, n - 1, max_frames).round().astype(np.int64))


def instance_histograms(
    points: NDArray[np.floating],
    ids: I32,
    frames: Iterable[Frame],
    depth_tolerance_m: float = 0.04,
) -> dict[int, F32]:
    """Instance id -> L1-normalised RGB histogram of the pixels showing its surface points."""
    uniq, index = np.unique(ids, return_inverse=True)
    n_bins = BINS**3
    counts = np.zeros(len(uniq) * n_bins, dtype=np.int64)
    pts = np.asarray(points, dtype=np.float64)
    shift = 8 - int(np.log2(BINS))
    for frame in frames:
        if frame.camera_to_world is None or len(pts) == 0:
            continue
        t = frame.camera_to_world
        cam = (pts - t[:3, 3]) @ t[:3, :3]
        z = cam[:, 2]
        ahead = z > 0.05
        fx, fy, cx, cy = frame.intrinsics
        u = np.full(len(z), -1, dtype=np.int64)
        v = np.full(len(z), -1, dtype=np.int64)
        u[ahead] = np.round(fx * cam[ahead, 0] / z[ahead] + cx).astype(np.int64)
        v[ahead] = np.round(fy * cam[ahead, 1] / z[ahead] + cy).astype(np.int64)
        h, w = (min(a, b) for a, b in zip(frame.depth_m.shape, frame.rgb.shape[:2], strict=True))
        inside = ahead & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        sel = np.flatnonzero(inside)
        measured = frame.depth_m[v[sel], u[sel]]
        sel = sel[(measured > 0) & (np.abs(measured - z[sel]) < depth_tolerance_m)]
        rgb = frame.rgb[v[sel], u[sel]].astype(np.int64) >> shift
        bins = (rgb[:, 0] * BINS + rgb[:, 1]) * BINS + rgb[:, 2]
        counts += np.bincount(index[sel] * n_bins + bins, minlength=len(counts))
    per = counts.reshape(len(uniq), n_bins)
    totals = per.sum(axis=1)
    return {
        int(i): (per[k] / totals[k]).astype(np.float32)
        for k, i in enumerate(uniq)
        if totals[k] >= MIN_PIXELS
    }
