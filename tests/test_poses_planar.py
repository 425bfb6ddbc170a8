"""Snapping estimated trajectories onto planar motion (tasks/poses/planar.py)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from tasks.poses import PoseConfig, PoseError
from tasks.poses.config import PoseMethod
from tasks.poses.estimate import planar_poses
from tasks.poses.planar import axis_rotation, rotation_vector, snap_to_plane

# base_link (x forward, z up) -> camera optical frame (z forward, y down), pitched 10 deg down
# and mounted off the base's centre, as a robot's camera is.
_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
BASE_T_CAMERA = np.eye(4)
BASE_T_CAMERA[:3, :3] = _OPTICAL @ axis_rotation(np.array([1.0, 0.0, 0.0]), np.deg2rad(-10))
BASE_T_CAMERA[:3, 3] = (0.12, 0.03, 0.8)
LIDAR: PoseMethod = "kiss_icp_lidar"


def base_pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = axis_rotation(np.array([0.0, 0.0, 1.0]), yaw)
    t[:3, 3] = (x, y, z)
    return t


def drive(n: int = 120) -> np.ndarray:
    """True world_T_camera of a robot driving a loop with spins (planar, floor at z = 0)."""
    s = np.linspace(0.0, 1.0, n)
    return np.stack([
        base_pose(2.0 * np.cos(2 * np.pi * u), 1.5 * np.sin(2 * np.pi * u), 6.0 * np.pi * u)
        @ BASE_T_CAMERA
        for u in s
    ])


def wobble(poses: np.ndarray, tilt_deg: float, lift_m: float, seed: int) -> np.ndarray:
    """Estimator-like error: a random tilt about a horizontal axis and height jitter."""
    rng = np.random.default_rng(seed)
    out = poses.copy()
    for i in range(1, len(poses)):
        a = rng.uniform(0.0, 2 * np.pi)
        axis = np.array([np.cos(a), np.sin(a), 0.0])
        out[i, :3, :3] = axis_rotation(axis, np.deg2rad(tilt_deg)) @ poses[i, :3, :3]
        out[i, 2, 3] += rng.normal(0.0, lift_m)
    return out


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([np.degrees(np.linalg.norm(rotation_vector(x[:3, :3].T @ y[:3, :3])))
                     for x, y in zip(a, b, strict=True)])


def frames_table(n: int, with_odometry: bool) -> pa.Table:
    odom = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]] * n if with_odometry else [None] * n
    return pa.table({
        "robot_id": ["r"] * n, "env_id": ["e"] * n, "log_id": ["l"] * n,
        "odom_pose": pa.array(odom, type=pa.list_(pa.float64(), 7)),
    })


def test_exactly_planar_motion_is_left_as_it_is() -> None:
    truth = drive()
    for up in (None, np.array([0.0, 0.0, 1.0])):
        found = snap_to_plane(truth, up)
        assert found is not None
        snapped, fit = found
        np.testing.assert_allclose(snapped, truth, atol=1e-9)
        assert fit.max_offset_m < 1e-9 and fit.tilt_p95_deg < 1e-6


def test_snapping_removes_tilt_and_height_jitter() -> None:
    truth = drive()
    noisy = wobble(truth, tilt_deg=0.6, lift_m=0.01, seed=3)
    before = rotation_error_deg(noisy, truth)
    for up, source in ((np.array([0.0, 0.0, 1.0]), "odometry frame"), (None, "rotation axes")):
        found = snap_to_plane(noisy, up)
        assert found is not None
        snapped, fit = found
        assert fit.normal_source == source
        after = rotation_error_deg(snapped, truth)
        assert np.median(after) < 0.25 * np.median(before)
        heights = snapped[:, 2, 3]
        # the first pose fixes the plane: its own height error (none here) carries over
        assert np.ptp(heights) < 1e-6 if up is not None else np.ptp(heights) < 0.01
        assert 0.4 < fit.tilt_p95_deg < 1.0 and fit.max_offset_m > 0.01


def test_the_normal_comes_from_rotation_axes_or_the_translation_plane() -> None:
    truth = drive()
    true_up = truth[0, :3, :3].T @ np.array([0.0, 0.0, 1.0])  # in the first camera's frame
    found = snap_to_plane(wobble(truth, 0.3, 0.0, seed=1))
    assert found is not None
    assert abs(abs(np.dot(found[1].normal, true_up)) - 1.0) < 1e-4
    # driving without turning: only the positions (a 2-D zigzag) fix the plane
    straight = np.stack([base_pose(0.1 * i, 0.3 * (i % 2), 0.0) @ BASE_T_CAMERA
                         for i in range(20)])
    found = snap_to_plane(straight)
    assert found is not None and found[1].normal_source == "translation plane"
    assert abs(abs(np.dot(found[1].normal, true_up)) - 1.0) < 1e-9
    line = np.stack([base_pose(0.1 * i, 0.0, 0.0) @ BASE_T_CAMERA for i in range(20)])
    assert snap_to_plane(line) is None


def test_auto_snaps_a_robot_but_not_a_handheld_camera() -> None:
    truth = drive()
    robot = wobble(truth, 0.6, 0.01, seed=0)
    frames = frames_table(len(truth), with_odometry=True)
    snapped, fit, done = planar_poses(frames, robot, LIDAR, PoseConfig())
    assert done and fit is not None and fit.normal_source == "odometry frame"
    assert np.median(rotation_error_deg(snapped, truth)) < 0.1
    # a person carrying the camera lifts and tilts it by far more than a scan matcher errs
    handheld = wobble(truth, 12.0, 0.15, seed=0)
    same, fit, done = planar_poses(frames, handheld, LIDAR, PoseConfig())
    assert not done and fit is not None and fit.tilt_p95_deg > 3.0
    assert same is handheld
    forced, _, done = planar_poses(frames, handheld, LIDAR, PoseConfig(planar="on"))
    assert done and np.ptp(forced[:, 2, 3]) < 1e-6
    off, fit, done = planar_poses(frames, robot, LIDAR, PoseConfig(planar="off"))
    assert off is robot and fit is None and not done


def test_auto_leaves_camera_tracks_short_tracks_and_the_logs_own_poses() -> None:
    truth = drive()
    robot = wobble(truth, 0.6, 0.01, seed=0)
    frames = frames_table(len(truth), with_odometry=True)
    for method in ("rgbd_odometry", "kiss_icp_depth", "odometry"):
        same, fit, done = planar_poses(frames, robot, method, PoseConfig())
        assert same is robot and fit is None and not done, method
    _, _, done = planar_poses(frames, robot, "rgbd_odometry", PoseConfig(planar="on"))
    assert done
    _, _, done = planar_poses(frames, robot, "odometry", PoseConfig(planar="on"))
    assert not done
    short = robot[:3]
    same, _, done = planar_poses(frames.slice(0, 3), short, LIDAR, PoseConfig())
    assert same is short and not done


def test_on_names_the_log_when_no_plane_is_fixed() -> None:
    line = np.stack([base_pose(0.1 * i, 0.0, 0.0) @ BASE_T_CAMERA for i in range(20)])
    frames = frames_table(len(line), with_odometry=False)
    with pytest.raises(PoseError, match=r"r/e/l: planar 'on'.*plane of motion"):
        planar_poses(frames, line, "rgbd_odometry", PoseConfig(planar="on"))
    same, fit, done = planar_poses(frames, line, LIDAR, PoseConfig())
    assert same is line and fit is None and not done
