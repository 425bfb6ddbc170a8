"""The poses stage: pick an estimator, run it, and write the poses table."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

import schemas
from tasks.frame_codec import in_frame_order
from tasks.poses.config import PoseConfig, PoseError, PoseMethod
from tasks.poses.frames_io import log_name
from tasks.poses.kiss_icp_depth import track_depth_kiss
from tasks.poses.kiss_icp_lidar import track_lidar
from tasks.poses.odometry import odometry_gap_problem, odometry_poses
from tasks.poses.planar import PlanarFit, snap_to_plane
from tasks.poses.rgbd_odometry import track_rgbd
from tasks.transforms import ate_rmse, matrix_to_pose7, pose7_to_matrix

F64 = NDArray[np.float64]
POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")


@dataclass
class PoseReport:
    """What ``estimate_poses`` did. ``n_failed_steps`` counts estimator steps that fell back to
    the constant-velocity prediction (for 'odometry': frames whose pose was interpolated)."""

    method: str
    n_frames: int
    wall_s: float
    frames_per_s: float
    n_failed_steps: int
    ate_m: float | None = None
    planar_fit: PlanarFit | None = None
    planar_snapped: bool = False


def resolve_method(frames: pa.Table, scans: pa.Table, config: PoseConfig) -> PoseMethod:
    """'auto': LiDAR odometry when the log has scans (wheel odometry drifts, a 360 deg scan
    matcher does not drift as fast), else the log's own poses, else RGB-D odometry."""
    if config.method != "auto":
        return config.method
    if scans.num_rows:
        return "kiss_icp_lidar"
    if odometry_gap_problem(frames, config.odom_max_gap_s) is None:
        return "odometry"
    return "rgbd_odometry"


#: The frames' image columns, which only the estimators that track from images read.
IMAGE_COLUMNS = ("rgb", "depth_mm")
IMAGE_METHODS = frozenset({"rgbd_odometry", "kiss_icp_depth"})


def frame_metadata_columns() -> list[str]:
    """Every frames column but the images: all that a log tracked by its LiDAR or its own
    odometry needs, so the stage does not hold every image the log recorded."""
    return [n for n in schemas.get_spec("frames").arrow_schema.names if n not in IMAGE_COLUMNS]


def anchor_to_odometry(frames: pa.Table, first_t_cam: F64) -> F64:
    """Place an estimated trajectory in the odom frame through the first frame that has an
    odom_pose; without one, the first camera pose is the world origin."""
    for i, p in enumerate(frames.column("odom_pose").to_pylist()):
        if p is not None:
            return pose7_to_matrix(p) @ np.linalg.inv(first_t_cam[i]) @ first_t_cam
    return first_t_cam


def travelled_m(poses: F64) -> float:
    return float(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1).sum())


def planar_poses(
    frames: pa.Table, poses: F64, method: PoseMethod, config: PoseConfig
) -> tuple[F64, PlanarFit | None, bool]:
    """An estimated trajectory snapped onto planar motion as ``config.planar`` says, the fit,
    and whether it was snapped. 'auto' considers LiDAR tracks only: a camera tracked by itself
    may be handheld, and a short handheld clip can look planar."""
    if config.planar == "off" or method == "odometry":
        return poses, None, False
    if config.planar == "auto" and (
        method != "kiss_icp_lidar" or travelled_m(poses) < config.planar_min_travel_m
    ):
        return poses, None, False
    has_odometry = any(p is not None for p in frames.column("odom_pose").to_pylist())
    found = snap_to_plane(poses, np.array([0.0, 0.0, 1.0]) if has_odometry else None)
    if found is None:
        if config.planar == "on":
            raise PoseError(f"log {log_name(frames)}: planar 'on' but the trajectory does not "
                            "fix a plane of motion (it hardly turns and moves along a line)")
        return poses, None, False
    snapped, fit = found
    within = (fit.max_offset_m <= config.planar_max_offset_m
              and fit.tilt_p95_deg <= config.planar_max_tilt_deg)
    if config.planar == "on" or within:
        return snapped, fit, True
    return poses, fit, False


def _estimate(
    frames: pa.Table, scans: pa.Table, method: PoseMethod, config: PoseConfig, progress: bool
) -> tuple[F64, list[str], int]:
    if method == "odometry":
        return odometry_poses(frames, config.odom_max_gap_s)
    if method == "kiss_icp_lidar":
        if not scans.num_rows:
            raise PoseError(f"log {log_name(frames)}: method 'kiss_icp_lidar' but no LiDAR scans")
        poses, failed = track_lidar(frames, scans, config, progress)
    elif method == "kiss_icp_depth":
        poses, failed = track_depth_kiss(frames, config, progress)
    else:
        poses, failed = track_rgbd(frames, config, progress)
    return anchor_to_odometry(frames, poses), [method] * frames.num_rows, failed


def estimate_poses(
    frames: pa.Table, scans: pa.Table, config: PoseConfig, fingerprint: str,
    progress: bool = False,
) -> tuple[pa.Table, PoseReport]:
    """Camera pose in the world frame for every frame of one log (a valid ``poses`` table).

    'auto' runs KISS-ICP on the log's LiDAR scans when it has any, else takes the log's own
    poses when they cover every frame (interior gaps up to ``odom_max_gap_s`` interpolated),
    else RGB-D odometry; an estimated trajectory is anchored to the odometry frame.
    """
    if frames.num_rows == 0:
        raise PoseError("estimate_poses: the frames table is empty")
    start = time.perf_counter()
    frames = in_frame_order(frames)
    method = resolve_method(frames, scans, config)
    poses, sources, failed = _estimate(frames, scans, method, config, progress)
    poses, fit, snapped = planar_poses(frames, poses, method, config)
    table = poses_table(frames, poses, sources, fingerprint)
    wall = time.perf_counter() - start
    report = PoseReport(method, frames.num_rows, round(wall, 3),
                        round(frames.num_rows / wall, 2) if wall > 0 else float("inf"), failed,
                        planar_fit=fit, planar_snapped=snapped)
    return table, report


def poses_table(frames: pa.Table, poses: F64, sources: list[str], fingerprint: str) -> pa.Table:
    pose7 = np.array([matrix_to_pose7(t) for t in poses], dtype=np.float64).reshape(-1, 7)
    columns: dict[str, pa.Array | pa.ChunkedArray] = {
        name: frames.column(name) for name in ("robot_id", "env_id", "log_id", "frame_idx",
                                               "stamp_ns")
    }
    for k, name in enumerate(POSE_COLUMNS):
        columns[name] = pa.array(pose7[:, k], type=pa.float64())
    columns["source"] = pa.array(sources, type=pa.string())
    columns["fingerprint"] = pa.array([fingerprint] * len(sources), type=pa.string())
    return schemas.validate("poses", pa.table(columns))


def trajectory_matrices(poses: pa.Table) -> F64:
    """Nx4x4 camera-to-world matrices of a poses table, in frame order."""
    ordered = poses.sort_by([("frame_idx", "ascending")])
    cols = np.stack([ordered.column(c).to_numpy() for c in POSE_COLUMNS], axis=1)
    return np.stack([pose7_to_matrix(row) for row in cols]) if len(cols) else np.zeros((0, 4, 4))


def evaluate_ate(poses: pa.Table, reference: F64) -> float:
    """RMSE (m) of camera positions after SE(3) alignment to ``reference`` (Nx4x4, frame order)."""
    return ate_rmse(trajectory_matrices(poses), np.asarray(reference, dtype=np.float64))
