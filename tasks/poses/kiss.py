"""Building KISS-ICP for the two point sources (depth clouds, LiDAR scans)."""

from __future__ import annotations

import numpy as np
from kiss_icp.config import load_config
from kiss_icp.kiss_icp import KissICP
from numpy.typing import NDArray

from tasks.poses.steps import is_rigid, translation_m

F64 = NDArray[np.float64]


def make_kiss_icp(
    voxel_size: float, min_range: float, max_range: float, fixed_threshold: float | None,
    threads: int,
) -> KissICP:
    # A bare KISSConfig() crashes in 1.3.0; load_config(None) fills every section.
    cfg = load_config(None)
    cfg.data.deskew = False  # no per-point timestamps in either source
    cfg.data.max_range = max_range
    cfg.data.min_range = min_range
    cfg.mapping.voxel_size = voxel_size
    cfg.registration.max_num_threads = threads
    # Its defaults (2 m initial threshold, 0.1 m motion gate) are tuned for cars; scale them to
    # the voxel so indoor motion of a few centimetres per frame updates the threshold.
    cfg.adaptive_threshold.initial_threshold = 2.0 * voxel_size
    cfg.adaptive_threshold.min_motion_th = 0.1 * voxel_size
    cfg.adaptive_threshold.fixed_threshold = fixed_threshold
    return KissICP(cfg)


def register_checked(kiss: KissICP, points: F64, max_step_m: float) -> bool:
    """One KISS-ICP step (its own ``register_frame``, minus de-skew) that refuses implausible jumps.

    A refused step keeps the prediction (``last_pose @ last_delta``: constant velocity, or the
    odometry step a caller put in ``last_delta``) and leaves the local map untouched, which
    ``register_frame`` cannot: it adds the scan before one could look at the result.
    """
    guess = kiss.last_pose @ kiss.last_delta
    frame = kiss.preprocessor.preprocess(points, np.zeros(0), kiss.last_delta)
    source, frame_downsample = kiss.voxelize(frame)
    sigma = kiss.adaptive_threshold.get_threshold()
    new_pose = np.asarray(
        kiss.registration.align_points_to_map(
            points=source, voxel_map=kiss.local_map, initial_guess=guess,
            max_correspondance_distance=3 * sigma, kernel=sigma,
        ),
        dtype=np.float64,
    )
    step = np.linalg.inv(kiss.last_pose) @ new_pose
    if not is_rigid(new_pose) or translation_m(step) > max_step_m:
        kiss.last_pose = guess
        return False
    kiss.adaptive_threshold.update_model_deviation(np.linalg.inv(guess) @ new_pose)
    kiss.local_map.update(frame_downsample, new_pose)
    kiss.last_delta, kiss.last_pose = step, new_pose
    return True
