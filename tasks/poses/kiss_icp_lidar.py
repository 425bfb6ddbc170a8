"""KISS-ICP on LiDAR scans, carried to the camera through the extrinsic and frame timestamps."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray
from tqdm import tqdm

from tasks.poses.config import PoseConfig, PoseError
from tasks.poses.frames_io import frame_stamps_s, log_name, scan_points
from tasks.poses.kiss import make_kiss_icp, register_checked
from tasks.transforms import interpolate_pose, pose7_to_matrix

F64 = NDArray[np.float64]


def lidar_trajectory(
    scans: pa.Table, config: PoseConfig, progress: bool = False
) -> tuple[F64, F64, int]:
    """(stamps in s, first-scan-to-scan poses Nx4x4, failed steps) of the scans in time order.

    Each step starts from the motion the log's odometry measured since the scan before, where
    both scans have an odometry pose and ``config.lidar_odometry_prior`` is set, else from
    KISS-ICP's constant-velocity prediction: a robot turning on the spot speeds up and slows
    down faster than that model follows, and a worse start both misleads the registration
    and widens KISS-ICP's adaptive correspondence threshold."""
    scans = scans.sort_by([("stamp_ns", "ascending")])
    kiss = make_kiss_icp(config.lidar_voxel_size_m, config.lidar_min_range_m,
                         config.lidar_max_range_m, config.kiss_fixed_threshold_m,
                         config.threads)
    motion = odometry_motion(scans) if config.lidar_odometry_prior else [None] * scans.num_rows
    poses = np.tile(np.eye(4), (scans.num_rows, 1, 1))
    failed = 0
    column = scans.column("points").to_pylist()
    for i, data in enumerate(tqdm(column, desc="kiss-icp lidar", disable=not progress)):
        measured = motion[i]
        if measured is not None:
            kiss.last_delta = measured
        ok = register_checked(kiss, scan_points(data), config.max_step_translation_m)
        failed += int(not ok and i > 0)
        poses[i] = kiss.last_pose
    return frame_stamps_s(scans), poses, failed


def odometry_motion(scans: pa.Table) -> list[F64 | None]:
    """Per scan (in table order), the sensor's motion since the scan before it by the log's
    odometry (previous_T_this); None for the first and where either scan has no odometry pose."""
    if "odom_pose" not in scans.column_names:
        return [None] * scans.num_rows
    odom = [None if p is None else pose7_to_matrix(p) for p in scans["odom_pose"].to_pylist()]
    return [None] + [
        None if a is None or b is None else np.linalg.inv(a) @ b
        for a, b in pairwise(odom)
    ]


def camera_t_lidar(scans: pa.Table, log: str) -> F64:
    extrinsics = [e for e in scans.column("t_camera_sensor").to_pylist() if e is not None]
    if not extrinsics:
        raise PoseError(f"log {log}: scans have no t_camera_sensor (camera_T_lidar); "
                        "cannot carry LiDAR poses to the camera")
    return np.asarray(extrinsics[0], dtype=np.float64).reshape(4, 4)


def poses_at(stamps: F64, poses: F64, query: F64, max_extrapolation_s: float, log: str) -> F64:
    """Poses at ``query`` times: interpolated inside the scan span, held at its ends."""
    lo, hi = stamps[0] - max_extrapolation_s, stamps[-1] + max_extrapolation_s
    outside = (query < lo) | (query > hi)
    if outside.any():
        raise PoseError(
            f"log {log}: {int(outside.sum())} frames lie outside the LiDAR scans' time span "
            f"[{stamps[0]:.3f}, {stamps[-1]:.3f}] s by more than {max_extrapolation_s} s"
        )
    out = np.empty((len(query), 4, 4))
    idx = np.searchsorted(stamps, query, side="right")
    for k, (t, j) in enumerate(zip(query, idx, strict=True)):
        if j == 0:
            out[k] = poses[0]
        elif j == len(stamps):
            out[k] = poses[-1]
        else:
            u = (t - stamps[j - 1]) / (stamps[j] - stamps[j - 1])
            out[k] = interpolate_pose(poses[j - 1], poses[j], float(u))
    return out


def track_lidar(
    frames: pa.Table, scans: pa.Table, config: PoseConfig, progress: bool
) -> tuple[F64, int]:
    """First-camera-to-camera poses (Nx4x4) at the frames' stamps, and the failed-step count."""
    log = log_name(frames)
    c_t_l = camera_t_lidar(scans, log)
    stamps, lidar0_t_lidar, failed = lidar_trajectory(scans, config, progress)
    at_frames = poses_at(stamps, lidar0_t_lidar, frame_stamps_s(frames),
                         config.lidar_max_extrapolation_s, log)
    lidar0_t_cam = at_frames @ np.linalg.inv(c_t_l)
    return np.linalg.inv(lidar0_t_cam[0]) @ lidar0_t_cam, failed
