"""How good the instance map could be on a world: the map stage's own fusion fed with the
world's true camera poses, and then with its object masks in place of segmentation.

The gap between the pipeline's map and the first says what pose error costs; between the first
and the second, what segmentation costs; what the second still misses is the depth sensor and
the voxel grid (depth noise, millimetres near and centimetres far, spreads a surface over the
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
    MASK_OFFSET,
    WorldTruth,
    match_map,
)
from tasks.mapping.build import LogForMap, build_map
from tasks.mapping.config import MapConfig
from tasks.mapping.persist import map_tables
from tasks.segment.labels_io import labels_to_png
from tasks.transforms import matrix_to_pose7

_POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")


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
    segments: pa.Table,
    seen: dict[int, NDArray[np.bool_]],
    config: MapConfig,
) -> dict[str, Any]:
    """Instance precision / recall / IoU (as bench map scores the pipeline's map) of the map
    fused from the pipeline's segments on true poses, and from true masks on true poses."""
    poses = true_poses(truth, frames)
    return {
        "true_poses": _scores(
            truth, fused_instance_voxels(frames, poses, segments, config), poses, seen
        ),
        "true_poses_and_masks": _scores(
            truth,
            fused_instance_voxels(frames, poses, true_segments(truth, frames), config),
            poses,
            seen,
        ),
        "rule": "the map stage's fusion (these map parameters) on the same frames with the "
        "world's camera poses instead of the poses stage's, first on the pipeline's segments, "
        "then on the world's object masks instead of segmentation; scored as 'instances' and "
        "'instances_within_one_voxel'",
    }
