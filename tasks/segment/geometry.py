"""Per-pixel geometry at working resolution: points, normals, colour and segment boundaries."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.segment.config import SegmentConfig

Intrinsics = tuple[float, float, float, float]
F32 = NDArray[np.float32]
Mask = NDArray[np.bool_]


@dataclass(frozen=True)
class WorkingFrame:
    """A frame reduced to working resolution; ``valid`` marks pixels with usable depth.

    Colour, points and normals are channel planes (3 x H x W): per-pixel vector arithmetic on
    contiguous planes runs about 4x faster than on interleaved H x W x 3 images."""

    lab: F32
    depth: F32
    points: F32
    normals: F32
    valid: Mask
    has_normal: Mask
    scale: int


def prepare_frame(
    rgb: NDArray[np.uint8], depth_m: NDArray[np.float32], intrinsics: Intrinsics,
    config: SegmentConfig,
) -> WorkingFrame:
    """``rgb`` is at the depth's size, or already reduced to about 1/downscale of it (a reduced
    JPEG decode: see iter_frames)."""
    s = config.downscale
    h, w = depth_m.shape[0] // s, depth_m.shape[1] // s
    reduced = s > 1 and rgb.shape[:2] == (-(-depth_m.shape[0] // s), -(-depth_m.shape[1] // s))
    if rgb.shape[:2] != depth_m.shape and not reduced:
        raise ValueError(f"rgb {rgb.shape[:2]} and depth {depth_m.shape} differ in size")
    offset = s // 2
    # Sampling keeps depth values real; averaging would invent depths across object borders.
    depth = np.ascontiguousarray(depth_m[offset::s, offset::s][:h, :w], dtype=np.float32)
    valid = (depth >= config.min_depth_m) & (depth <= config.max_depth_m)
    depth = np.where(valid, depth, np.float32(0))
    if reduced or s == 1:
        small = np.ascontiguousarray(rgb[:h, :w])
    else:
        small = np.asarray(cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA), dtype=np.uint8)
    lab = np.ascontiguousarray(
        cv2.cvtColor(small, cv2.COLOR_RGB2LAB).astype(np.float32).transpose(2, 0, 1)
    )

    fx, fy, cx, cy = intrinsics
    u = ((np.arange(w) * s + offset - cx) / fx).astype(np.float32)
    v = ((np.arange(h) * s + offset - cy) / fy).astype(np.float32)
    # Normals come from smoothed depth; points keep the raw depth so that pixels next to a depth
    # edge are not pulled towards the surface across it.
    points = _back_project(depth, u, v)
    normals, has_normal = _normals(
        _back_project(_smooth_depth(depth, valid, config.depth_smoothing_px), u, v), valid
    )
    return WorkingFrame(lab, depth, points, normals, valid, has_normal, s)


def _back_project(depth: F32, u: F32, v: F32) -> F32:
    return np.stack([depth * u[None, :], depth * v[:, None], depth])


def _smooth_depth(depth: F32, valid: Mask, size: int) -> F32:
    if size <= 1:
        return depth
    weight = valid.astype(np.float32)
    total = cv2.boxFilter(depth, -1, (size, size), normalize=False)
    count = cv2.boxFilter(weight, -1, (size, size), normalize=False)
    out = np.divide(total, count, out=np.zeros_like(depth), where=count > 0)
    return np.where(valid, out, np.float32(0)).astype(np.float32)


def _normals(points: F32, valid: Mask) -> tuple[F32, Mask]:
    """Unit normals facing the camera, from central differences of the point map."""
    gx = np.zeros_like(points)
    gy = np.zeros_like(points)
    gx[:, :, 1:-1] = points[:, :, 2:] - points[:, :, :-2]
    gy[:, 1:-1] = points[:, 2:] - points[:, :-2]
    normals = _cross(gy, gx)
    length = np.sqrt(dot3(normals, normals))
    kernel = np.ones((3, 3), np.uint8)
    has_normal = cv2.erode(valid.astype(np.uint8), kernel, borderValue=0).astype(bool)
    has_normal &= length > 0
    normals /= np.where(has_normal, length, 1.0)
    normals[:, ~has_normal] = 0
    return normals, has_normal


def _cross(a: F32, b: F32) -> F32:
    """a x b of two 3 x H x W plane stacks."""
    out = np.empty_like(a)
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


def dot3(a: F32, b: NDArray[np.float32]) -> F32:
    """Per-pixel dot product of a 3 x H x W plane stack with another, or with a 3-vector."""
    return np.asarray(a[0] * b[0] + a[1] * b[1] + a[2] * b[2], dtype=np.float32)


@dataclass(frozen=True)
class Boundaries:
    """Pixels whose right or lower neighbour lies across a boundary: a depth jump (``depth``),
    depth or normal (``geometric``), any kind including colour (``any``), and depth, normal or a
    colour step of at least ``recut_colour_edge`` (``strong``: see clustering._recut)."""

    depth: Mask
    geometric: Mask
    any: Mask
    strong: Mask


def boundary_mask(frame: WorkingFrame, config: SegmentConfig) -> Boundaries:
    cos_edge = np.float32(np.cos(np.deg2rad(config.normal_edge_deg)))
    colour_sq = np.float32(config.colour_edge**2)
    strong_sq = np.float32((config.recut_colour_edge or np.inf) ** 2)
    jumps = np.zeros(frame.depth.shape, dtype=bool)
    geometric = np.zeros(frame.depth.shape, dtype=bool)
    colour_edges = np.zeros(frame.depth.shape, dtype=bool)
    strong_edges = np.zeros(frame.depth.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        pa, pb = tuple(a), tuple(b)
        ca, cb = (slice(None), *pa), (slice(None), *pb)  # the same pixels in a plane stack
        za, zb = frame.depth[pa], frame.depth[pb]
        # Only between two readings: a pixel next to a depth hole is no boundary, and counting
        # it as one ate the rim of every small object with holes in its depth.
        read = (za > 0) & (zb > 0)
        jump = read & (np.abs(za - zb) > config.depth_edge_ratio * np.minimum(za, zb))
        both_normals = frame.has_normal[pa] & frame.has_normal[pb]
        bend = both_normals & (dot3(frame.normals[ca], frame.normals[cb]) < cos_edge)
        dlab = frame.lab[ca] - frame.lab[cb]
        colour_step = dot3(dlab, dlab)
        jumps[pa] |= jump
        geometric[pa] |= jump | bend
        colour_edges[pa] |= colour_step > colour_sq
        strong_edges[pa] |= colour_step > strong_sq
    return Boundaries(jumps, geometric, geometric | colour_edges, geometric | strong_edges)


def label_extents(labels: NDArray[np.int32], count: int, frame: WorkingFrame) -> F32:
    """3D bounding-box diagonal of each label 0..count over pixels with depth (0 if none)."""
    flat = labels.ravel()
    keep = (flat > 0) & frame.valid.ravel()
    ids = flat[keep]
    extents = np.zeros(count + 1, dtype=np.float32)
    if ids.size == 0:
        return extents
    order = np.argsort(ids, kind="stable")
    ids = ids[order]
    pts = np.take(frame.points.reshape(3, -1), np.flatnonzero(keep)[order], axis=1)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    span = np.stack([np.maximum.reduceat(c, starts) - np.minimum.reduceat(c, starts) for c in pts])
    extents[ids[starts]] = np.sqrt(dot3(span, span))
    return extents
