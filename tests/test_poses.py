"""Poses stage on camera logs: 7-Scenes accuracy, the log's own odometry, gaps and anchoring."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import schemas
from tasks.poses import PoseConfig, PoseError, estimate_poses, evaluate_ate, trajectory_matrices
from tasks.poses.bench import empty_scans, sevenscenes_frames
from tasks.poses.estimate import POSE_COLUMNS
from tasks.transforms import matrix_to_pose7
from tests.conftest import require_data

N_TEST_FRAMES = 150


@pytest.fixture(scope="module")
def kitchen() -> tuple[pa.Table, np.ndarray]:
    return sevenscenes_frames(require_data("sevenscenes-redkitchen"), N_TEST_FRAMES)


def with_odometry(frames: pa.Table, poses: list[np.ndarray | None]) -> pa.Table:
    pose7 = [list(matrix_to_pose7(p)) if p is not None else None for p in poses]
    source = ["dataset" if p is not None else None for p in poses]
    i = frames.schema.get_field_index("odom_pose")
    frames = frames.set_column(i, "odom_pose", pa.array(pose7, pa.list_(pa.float64(), 7)))
    j = frames.schema.get_field_index("odom_source")
    return frames.set_column(j, "odom_source", pa.array(source, pa.string()))


@pytest.mark.slow
def test_rgbd_odometry_tracks_sevenscenes(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames, reference = kitchen
    poses, report = estimate_poses(frames, empty_scans(), PoseConfig(), "fp")
    assert report.method == "rgbd_odometry"
    assert report.n_frames == N_TEST_FRAMES and report.n_failed_steps == 0
    assert set(poses.column("source").to_pylist()) == {"rgbd_odometry"}
    assert evaluate_ate(poses, reference) < 0.05
    np.testing.assert_allclose(trajectory_matrices(poses)[0], np.eye(4), atol=1e-12)


@pytest.mark.slow
def test_kiss_icp_depth_tracks_sevenscenes(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames, reference = kitchen
    config = PoseConfig(method="kiss_icp_depth")
    poses, report = estimate_poses(frames, empty_scans(), config, "fp")
    assert report.method == "kiss_icp_depth"
    assert evaluate_ate(poses, reference) < 0.10


def test_estimators_are_deterministic(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    """KISS-ICP repeats bit for bit. Open3D's RGB-D odometry on one thread did here too, but once,
    on another machine, two runs ended 5 um apart at the last of 20 poses (the cause was not
    found), so its poses are held to 0.1 mm. On two threads they differ by 0.3-2.5 mm."""
    frames = kitchen[0].slice(0, 20)
    for method in ("rgbd_odometry", "kiss_icp_depth"):
        config = PoseConfig(method=method)  # type: ignore[arg-type]
        first, _ = estimate_poses(frames, empty_scans(), config, "fp")
        second, _ = estimate_poses(frames, empty_scans(), config, "fp")
        if method == "kiss_icp_depth":
            assert first.equals(second), method
            continue
        pose = list(POSE_COLUMNS)
        assert first.drop_columns(pose).equals(second.drop_columns(pose)), method
        np.testing.assert_allclose(
            trajectory_matrices(first), trajectory_matrices(second), rtol=0, atol=1e-4
        )


def test_odometry_is_copied_when_every_frame_has_it(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames, reference = kitchen
    frames = with_odometry(frames, list(reference))
    start = time.perf_counter()
    poses, report = estimate_poses(frames, empty_scans(), PoseConfig(), "fp-1")
    assert time.perf_counter() - start < 1.0  # no images decoded
    assert report.method == "odometry" and report.n_failed_steps == 0
    schemas.validate("poses", poses)
    # 7-Scenes rotations are orthonormal to about 1e-4 only; quaternions store the nearest one.
    np.testing.assert_allclose(trajectory_matrices(poses), reference, atol=1e-3)
    assert set(poses.column("source").to_pylist()) == {"dataset"}
    assert set(poses.column("fingerprint").to_pylist()) == {"fp-1"}
    assert poses.column("frame_idx").to_pylist() == list(range(N_TEST_FRAMES))


def test_short_odometry_gaps_are_interpolated(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames, reference = kitchen
    gappy: list[np.ndarray | None] = list(reference)
    for i in range(40, 46):  # 0.23 s at 30 Hz
        gappy[i] = None
    poses, report = estimate_poses(with_odometry(frames, gappy), empty_scans(), PoseConfig(), "fp")
    assert report.method == "odometry" and report.n_failed_steps == 6
    filled = trajectory_matrices(poses)[40:46, :3, 3]
    assert np.linalg.norm(filled - reference[40:46, :3, 3], axis=1).max() < 0.02


def test_unfillable_odometry_gap(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames, reference = kitchen
    gappy: list[np.ndarray | None] = [None, *reference[1:]]
    frames = with_odometry(frames, gappy)
    with pytest.raises(PoseError, match=r"redkitchen.*odom_pose"):
        estimate_poses(frames, empty_scans(), PoseConfig(method="odometry"), "fp")
    with pytest.raises(PoseError, match="no LiDAR scans"):
        estimate_poses(frames, empty_scans(), PoseConfig(method="kiss_icp_lidar"), "fp")


def test_estimate_is_anchored_to_partial_odometry(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    """Without full odometry 'auto' estimates, placing the track where the odometry says."""
    frames, reference = kitchen
    frames = frames.slice(0, 30)
    partial: list[np.ndarray | None] = [None] * 30
    partial[3] = reference[3]
    poses, report = estimate_poses(with_odometry(frames, partial), empty_scans(), PoseConfig(),
                                   "fp")
    assert report.method == "rgbd_odometry"
    track = trajectory_matrices(poses)
    np.testing.assert_allclose(track[3], reference[3], atol=1e-3)
    assert np.abs(track[:, :3, 3] - reference[:30, :3, 3]).max() < 0.03


def test_frames_without_depth_count_as_failed_steps(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames = kitchen[0].slice(0, 20)
    depth = frames.column("depth_mm").to_pylist()
    depth[7] = None
    depth[8] = b"not a depth payload"
    i = frames.schema.get_field_index("depth_mm")
    frames = frames.set_column(i, "depth_mm", pa.array(depth, pa.binary()))
    for method in ("rgbd_odometry", "kiss_icp_depth"):
        config = PoseConfig(method=method)  # type: ignore[arg-type]
        poses, report = estimate_poses(frames, empty_scans(), config, "fp")
        assert report.n_failed_steps == 2, method
        assert np.isfinite(trajectory_matrices(poses)).all()


def test_mixed_intrinsics_and_empty_logs_are_refused(kitchen: tuple[pa.Table, np.ndarray]) -> None:
    frames = kitchen[0].slice(0, 5)
    fx = pa.array([585.0, 585.0, 590.0, 585.0, 585.0], pa.float64())
    frames = frames.set_column(frames.schema.get_field_index("fx"), "fx", fx)
    with pytest.raises(PoseError, match="different intrinsics"):
        estimate_poses(frames, empty_scans(), PoseConfig(), "fp")
    with pytest.raises(PoseError, match="empty"):
        estimate_poses(frames.slice(0, 0), empty_scans(), PoseConfig(), "fp")


def test_config_rejects_unknown_settings() -> None:
    with pytest.raises(ValueError):
        PoseConfig(method="slam")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        PoseConfig(voxel=0.1)  # type: ignore[call-arg]
    assert PoseConfig.model_validate(PoseConfig().model_dump()) == PoseConfig()


def test_bench_reports_both_methods(data_root: Path) -> None:
    require_data("sevenscenes-redkitchen")
    from tasks.poses.bench import bench_poses

    result = bench_poses(data_root, n_frames=10)
    assert set(result) == {"rgbd_odometry", "kiss_icp_depth"}
    assert all(r["n_frames"] == 10 and r["ate_m"] >= 0 for r in result.values())
