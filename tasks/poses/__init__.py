"""Camera poses of a log: its own odometry, or KISS-ICP (LiDAR / depth) or RGB-D odometry."""

from tasks.poses.config import PoseConfig, PoseError, PoseMethod
from tasks.poses.estimate import PoseReport, estimate_poses, evaluate_ate, trajectory_matrices

__all__ = [
    "PoseConfig",
    "PoseError",
    "PoseMethod",
    "PoseReport",
    "estimate_poses",
    "evaluate_ate",
    "trajectory_matrices",
]
