"""How good the instance map could be on a world: the map stage's own fusion fed with the
world's true camera poses, with its object masks in place of segmentation, and with both.

The pipeline's map (its poses, its segments) and these three make a two-by-two: each pair that
differs in one input says what that input costs. What the last still misses is the depth sensor
and the voxel grid (depth noise, millimetres near and centimetres far, spreads a surface over the
voxels beside it, which strict voxel equality counts against the map).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from schemas.tables import validate
from tasks.benchmark.ground_truth import (
    LINK_TOLERANCE_VOXELS,
    OBJECT_MIN_EXTENT_M,
    WorldTruth,
    match_map,
)
from tasks.mapping.build import LogForMap, build_map
from tasks.mapping.config import MapConfig
from tasks.mapping.persist import map_tables
from tasks.mapping.voxel_keys import pack, voxel_indices
from tasks.segment.labels_io import labels_to_png
from tasks.transforms import matrix_to_pose7
from tasks.world.ground_truth import MASK_OFFSET

_POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")

#: Rigid displacements (millimetres) at which shifted_truth_iou scores the world's own surfaces.
SHIFTS_MM = (1, 2, 4, 8, 13, 20)


def _world_frames(truth: WorldTruth, frames: pa.Table) -> list[tuple[int, int, int]]:
    """(frame_idx, stamp_ns, world frame number) of the log's frames the world has truth for."""
    cols = frames.select(["frame_idx", "stamp_ns"]).to_pydict()
    return [
        (int(i), int(s), truth.frame_of_stamp[int(s)])
        for i, s in zip(cols["frame_idx"], cols["stamp_ns"], strict=True)
        if int(s) in truth.frame_of_stamp
    ]


def true_poses(truth: WorldTruth, frames: pa.Table) -> pa.Table:
    """The camera poses the world was rendered from, in the columns the map reads."""
    rows = _world_frames(truth, frames)
    poses = [matrix_to_pose7(truth.camera_poses[world]) for _, _, world in rows]
    table: dict[str, Any] = {
        "frame_idx": pa.array([i for i, _, _ in rows], pa.int32()),
        "stamp_ns": pa.array([s for _, s, _ in rows], pa.int64()),
    }
    for k, name in enumerate(_POSE_FIELDS):
        table[name] = pa.array([p[k] for p in poses], pa.float64())
    return pa.table(table)


def true_segments(truth: WorldTruth, frames: pa.Table) -> pa.Table:
    """Each frame's ground-truth object mask as a segment label image (object id + 1)."""
    rows = _world_frames(truth, frames)
    masks = [labels_to_png(truth.mask(world) + MASK_OFFSET) for _, _, world in rows]
    return pa.table(
        {"frame_idx": pa.array([i for i, _, _ in rows], pa.int32()), "labels_png": masks}
    )


def fused_instance_voxels(
    frames: pa.Table, poses: pa.Table, segments: pa.Table, config: MapConfig
) -> pa.Table:
    """The voxels table build_map makes of these inputs, as the map stage stores it (the
    schema's float32 voxel size included, which the ground-truth matching voxelises with)."""
    m = build_map([LogForMap("ceiling", frames, poses, segments)], config)
    return validate("voxels", map_tables(m, "ceiling", "ceiling", "")[0])


def shifted_truth_iou(
    truth: WorldTruth, voxel_size: float, shifts_mm: tuple[int, ...] = SHIFTS_MM, seed: int = 0
) -> dict[str, float]:
    """Mean strict voxel IoU of each object's surface (objects above 5 cm) with the same surface
    moved rigidly by d millimetres in a random direction (seeded, one per object and shift):
    what a map exact but for a position error d would score under strict matching. Whole
    surfaces, as the seen parts end on voxel faces (see observed_samples), where any shift
    spills into the next voxel, which no map of the seen surface itself would do."""
    rng = np.random.default_rng(seed)
    ious: dict[int, list[float]] = {d: [] for d in shifts_mm}
    for o in truth.objects:
        pts = truth.points(int(o["id"]))
        ijk = voxel_indices(pts, voxel_size)
        if (ijk.max(axis=0) - ijk.min(axis=0) + 1).max() * voxel_size < OBJECT_MIN_EXTENT_M:
            continue
        here = np.unique(pack(ijk))
        for d in shifts_mm:
            step = rng.normal(size=3)
            step *= d / 1000 / np.linalg.norm(step)
            moved = np.unique(pack(voxel_indices(pts + step, voxel_size)))
            shared = len(np.intersect1d(here, moved, assume_unique=True))
            ious[d].append(shared / (len(here) + len(moved) - shared))
    return {f"{d}mm": float(np.mean(v)) if v else 0.0 for d, v in ious.items()}


def _scores(
    truth: WorldTruth, voxels: pa.Table, poses: pa.Table, seen: dict[int, NDArray[np.bool_]]
) -> dict[str, Any]:
    keys = ("precision", "recall", "mean_iou")
    strict = match_map(truth, voxels, poses, seen)
    near = match_map(truth, voxels, poses, seen, tolerance_voxels=LINK_TOLERANCE_VOXELS)
    return {
        "strict": {k: strict[k] for k in keys},
        "within_one_voxel": {k: near[k] for k in keys},
        "n_map_instances": strict["n_instances"],
    }


def map_ceilings(
    truth: WorldTruth,
    frames: pa.Table,
    poses: pa.Table,
    segments: pa.Table,
    seen: dict[int, NDArray[np.bool_]],
    config: MapConfig,
    masks: pa.Table,
    masks_on_poses: pa.Table,
) -> dict[str, Any]:
    """Instance precision / recall / IoU (as bench map scores the pipeline's map) of the map
    fused from the pipeline's segments on true poses, from true masks (``masks``:
    true_segments) on the pipeline's ``poses`` (``masks_on_poses``: fused_instance_voxels of
    them there, which the caller also grades the map's labels against), and from true masks on
    true poses."""
    exact = true_poses(truth, frames)
    return {
        "true_poses": _scores(
            truth, fused_instance_voxels(frames, exact, segments, config), exact, seen
        ),
        "true_masks": _scores(truth, masks_on_poses, poses, seen),
        "true_poses_and_masks": _scores(
            truth, fused_instance_voxels(frames, exact, masks, config), exact, seen
        ),
        "truth_shifted_strict_iou": shifted_truth_iou(truth, config.voxel_size),
        "rule": "the map stage's fusion (these map parameters) on the same frames: the "
        "pipeline's segments on the world's camera poses instead of the poses stage's, the "
        "world's object masks instead of segmentation on the poses stage's poses, and the "
        "masks on the world's poses; scored as 'instances' and 'instances_within_one_voxel'; "
        "truth_shifted_strict_iou: each object's whole surface against itself moved rigidly by "
        "that much in a random direction, mean strict voxel IoU over objects above 5 cm",
    }
