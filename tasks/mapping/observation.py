"""What the instance map takes from one frame before fusing it: its segment points in the world,
their voxel keys, and each segment's outline samples. None of it depends on the map, so a
builder computes it for the next frames in worker threads while the map fuses this one."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.config import MapConfig
from tasks.mapping.voxel_keys import pack, unique_sorted, voxel_indices

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
F64 = NDArray[np.float64]
Intrinsics = tuple[float, float, float, float]

#: How far outside a segment (full-resolution pixels) its outline is sampled: past the mixed
#: depth of the edge pixels themselves. Segments this close to an image edge touch it.
OUTLINE_GAP_PX = 6

#: Columns of FrameObservation.outline.
STEPS, FLUSH, WHOLE = 0, 1, 2
#: Kinds of outline sample: the depth just outside lies beyond the segment's surface, about on
#: it, or nearer (something in front covers the outline).
_STEP, _FLUSH, _HIDDEN = 0, 1, 2


@dataclass(frozen=True)
class FrameObservation:
    """``points`` (world, metres) and ``segs`` (0 background, 1..N segments) of the fused depth
    pixels, ordered by ``keys``, their instance-voxel keys (ascending; pixels of one voxel in
    image order); ``occupancy_keys`` the distinct occupancy voxels they hit (ascending);
    ``outline`` per segment id s: [s, STEPS] and [s, FLUSH] its outline samples that were depth
    steps and flush, [s, WHOLE] 1 when the segment was seen whole (see ``_seen_whole``), else 0
    (None: the image is too small to sample)."""

    points: F64
    segs: I32
    keys: I64
    occupancy_keys: I64
    outline: I64 | None


def observe_frame(
    config: MapConfig,
    labels: NDArray[np.integer],
    depth_m: NDArray[np.floating],
    intrinsics: Intrinsics,
    camera_to_world: NDArray[np.floating],
) -> FrameObservation:
    s = config.pixel_stride
    depth = np.asarray(depth_m[::s, ::s], dtype=np.float64)
    x_ratio, y_ratio = _pixel_ratios(depth.shape, intrinsics, s)
    valid = (depth > 0) & (depth < config.depth_max)
    d = depth[valid]
    cam = np.column_stack([x_ratio[valid] * d, y_ratio[valid] * d, d])
    t = np.asarray(camera_to_world, dtype=np.float64)
    points = cam @ t[:3, :3].T + t[:3, 3]
    segs = np.asarray(labels[::s, ::s], dtype=np.int32)[valid]
    keys = pack(voxel_indices(points, config.voxel_size))
    order = np.argsort(keys, kind="stable")
    return FrameObservation(
        points=points[order],
        segs=segs[order],
        keys=keys[order],
        occupancy_keys=unique_sorted(pack(voxel_indices(points, config.occupancy_voxel)))[0],
        outline=_outline_counts(config, labels, depth_m) if len(points) else None,
    )


@lru_cache(maxsize=8)
def _pixel_ratios(
    shape: tuple[int, ...], intrinsics: Intrinsics, stride: int
) -> tuple[F64, F64]:
    """(u - cx) / fx and (v - cy) / fy of every stride-th pixel (read-only, shared)."""
    fx, fy, cx, cy = intrinsics
    u = np.arange(shape[1]) * stride
    v = np.arange(shape[0]) * stride
    xr = np.broadcast_to((u - cx) / fx, shape)
    yr = np.broadcast_to(((v - cy) / fy)[:, None], shape)
    return xr, yr


_Image = TypeVar("_Image", I64, F64)


def _outline_views(image: _Image, g: int) -> list[tuple[_Image, _Image, _Image]]:
    """(pixel, the pixel g further out, the pixel g further in) as aligned views of an image,
    for each of the four directions an outline can face."""
    mid, ahead, behind = slice(g, -g), slice(2 * g, None), slice(None, -2 * g)
    return [
        (image[:, mid], image[:, ahead], image[:, behind]),
        (image[:, mid], image[:, behind], image[:, ahead]),
        (image[mid, :], image[ahead, :], image[behind, :]),
        (image[mid, :], image[behind, :], image[ahead, :]),
    ]


def _outline_counts(
    config: MapConfig, labels: NDArray[np.integer], depth_m: NDArray[np.floating]
) -> I64 | None:
    """Sample each segment's outline: just outside it, is the measured depth further than the
    segment's own surface carried on across the outline (it stands out in front of what is
    behind it), about there (a surface the segmentation cut), or nearer (something in front
    hides the outline)? The surface is carried on in inverse depth, which is linear across the
    image for a plane, so a table seen at a grazing angle is flush however fast its depth grows.
    Returns the FrameObservation.outline columns."""
    s = config.pixel_stride
    segs = np.asarray(labels[::s, ::s], dtype=np.int64)
    depth = np.asarray(depth_m[::s, ::s], dtype=np.float64)
    g = max(1, round(OUTLINE_GAP_PX / s))
    if min(segs.shape) <= 2 * g:
        return None
    step_m = config.outline_step_m
    codes = []
    for (seg, seg_out, seg_in), (d, d_out, d_in) in zip(
        _outline_views(segs, g), _outline_views(depth, g), strict=True
    ):
        edge = (seg > 0) & (seg_out != seg) & (seg_in == seg)
        edge &= (d > 0) & (d_out > 0) & (d_in > 0)
        carried = 2.0 / d[edge] - 1.0 / d_in[edge]
        expected = np.where(carried > 0, 1.0 / np.maximum(carried, 1e-9), np.inf)
        diff = d_out[edge] - expected
        kind = np.select([diff > step_m, diff < -step_m], [_STEP, _HIDDEN], _FLUSH)
        codes.append(seg[edge] * 3 + kind)
    n = int(segs.max()) + 1
    samples = np.bincount(np.concatenate(codes), minlength=3 * n).reshape(n, 3)
    whole = _seen_whole(config, segs, g, samples)
    return np.column_stack([samples[:, _STEP], samples[:, _FLUSH], whole]).astype(np.int64)


def _seen_whole(config: MapConfig, segs: I64, g: int, samples: I64) -> NDArray[np.bool_]:
    """Per segment id, whether the frame shows the segment whole: clear of the image edges in
    ``config.whole_view_edges``, and with at most ``config.max_hidden_outline`` of its outline
    samples hidden by something nearer."""
    bands = {
        "top": segs[:g],
        "bottom": segs[-g:],
        "left": segs[:, :g],
        "right": segs[:, -g:],
    }
    cut = np.zeros(len(samples), dtype=bool)
    for edge in config.whole_view_edges:
        cut[bands[edge].ravel()] = True
    hidden = samples[:, _HIDDEN] > config.max_hidden_outline * samples.sum(axis=1)
    return np.asarray(~cut & ~hidden)
