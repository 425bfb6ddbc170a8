"""KISS-ICP on point clouds back-projected from the depth images."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray
from tqdm import tqdm

from tasks.frame_codec import rows_in_batches
from tasks.poses.config import PoseConfig
from tasks.poses.frames_io import back_project, camera_intrinsics, decode_depth
from tasks.poses.kiss import make_kiss_icp, register_checked

F64 = NDArray[np.float64]
MIN_POINTS = 100


def track_depth_kiss(frames: pa.Table, config: PoseConfig, progress: bool) -> tuple[F64, int]:
    """First-camera-to-camera poses (Nx4x4) and the failed-step count.

    A frame with fewer than ``MIN_POINTS`` depth points or an implausible registration keeps the
    constant-velocity prediction.
    """
    cam = camera_intrinsics(frames)
    kiss = make_kiss_icp(config.depth_voxel_size_m, config.depth_min_range_m,
                         config.depth_max_range_m, config.kiss_fixed_threshold_m,
                         config.threads)
    n = frames.num_rows
    poses = np.tile(np.eye(4), (n, 1, 1))
    failed = 0
    rows = rows_in_batches(frames.select(["depth_mm"]))
    for i, row in enumerate(tqdm(rows, total=n, desc="kiss-icp depth", disable=not progress)):
        depth = decode_depth(row["depth_mm"], cam)
        points = back_project(depth, cam, config.depth_stride) if depth is not None else None
        if points is None or len(points) < MIN_POINTS:
            kiss.last_pose = kiss.last_pose @ kiss.last_delta
            ok = False
        else:
            ok = register_checked(kiss, points, config.max_step_translation_m)
        failed += int(not ok and i > 0)
        poses[i] = kiss.last_pose
    return poses, failed
