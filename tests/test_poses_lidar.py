"""Poses from LiDAR: KISS-ICP on a synthetic 16-beam scan sequence, and on real KITTI scans."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
import pytest

import schemas
from tasks.o3d import o3d
from tasks.poses import PoseConfig, PoseError, estimate_poses, evaluate_ate
from tasks.poses.kiss_icp_lidar import lidar_trajectory, odometry_motion
from tasks.transforms import matrix_to_pose7
from tests.conftest import require_data

SCAN_HZ, FRAME_HZ, N_SCANS = 10, 30, 60
# Camera optical frame (z forward, y down) from the LiDAR frame (x forward, z up), 10 cm apart.
CAMERA_T_LIDAR = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.1], [1.0, 0.0, 0.0, -0.05], [0.0, 0.0, 0.0, 1.0]]
)


def room_scene() -> o3d.t.geometry.RaycastingScene:
    """An 8 x 6 x 3 m room with a table, shelves, a sofa and a pillar."""
    scene = o3d.t.geometry.RaycastingScene()
    boxes = [((8.0, 6.0, 3.0), (-4.0, -3.0, 0.0)), ((1.6, 0.9, 0.75), (1.0, 0.8, 0.0)),
             ((0.4, 2.0, 2.0), (-3.9, -1.5, 0.0)), ((2.2, 0.9, 0.8), (-1.5, -2.9, 0.0)),
             ((0.5, 0.5, 3.0), (-0.5, 1.8, 0.0)), ((0.8, 0.8, 1.2), (2.8, -2.6, 0.0))]
    for size, corner in boxes:
        mesh = o3d.t.geometry.TriangleMesh.create_box(*size).translate(corner)
        scene.add_triangles(mesh)
    return scene


def _yaw_pose(yaw: float, position: tuple[float, float, float]) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    pose[:3, 3] = position
    return pose


def world_t_lidar(t: float) -> np.ndarray:
    """An arc through the room at 1.1 m height, yaw following the direction of travel."""
    a = 0.35 * t
    return _yaw_pose(a + np.pi / 2, (1.8 * np.cos(a) - 0.5, 1.2 * np.sin(a) - 0.5, 1.1))


def scan_directions() -> np.ndarray:
    elevation = np.radians(np.linspace(-15, 15, 16))
    azimuth = np.radians(np.arange(0, 360, 0.5))
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    rays = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    return rays.reshape(-1, 3)


def scan(
    scene: o3d.t.geometry.RaycastingScene, dirs: np.ndarray, world_t_sensor: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """The points (sensor frame, float32) the beams ``dirs`` hit from this pose, with 1 cm of
    range noise."""
    origin = np.tile(world_t_sensor[:3, 3], (len(dirs), 1))
    rays = np.hstack([origin, dirs @ world_t_sensor[:3, :3].T])
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    ok = np.isfinite(hit)
    ranges = hit[ok] + rng.normal(0, 0.01, ok.sum())
    return (dirs[ok] * ranges[:, None]).astype("<f4")


def synthetic_log() -> tuple[pa.Table, pa.Table, np.ndarray]:
    """(frames without images, scans, true camera-to-world poses at the frame stamps)."""
    scene, dirs, rng = room_scene(), scan_directions(), np.random.default_rng(0)
    stamps = [i * 1_000_000_000 // SCAN_HZ for i in range(N_SCANS)]
    clouds = [scan(scene, dirs, world_t_lidar(ns * 1e-9), rng) for ns in stamps]
    n = len(stamps)
    scans = pa.table({
        "robot_id": ["sim"] * n, "env_id": ["room"] * n, "log_id": ["arc"] * n,
        "scan_idx": list(range(n)), "stamp_ns": stamps, "sensor_frame": ["lidar"] * n,
        "n_points": [len(c) for c in clouds], "points": [c.tobytes() for c in clouds],
        "t_camera_sensor": [CAMERA_T_LIDAR.ravel().tolist()] * n, "odom_pose": [None] * n,
        "fingerprint": ["s"] * n,
    })
    frame_ns = list(range(0, stamps[-1] + 1, 1_000_000_000 // FRAME_HZ))
    m = len(frame_ns)
    cols: dict[str, list[Any]] = {
        "robot_id": ["sim"] * m, "env_id": ["room"] * m, "log_id": ["arc"] * m,
        "frame_idx": list(range(m)), "stamp_ns": frame_ns, "camera_frame": ["camera"] * m,
        "width": [640] * m, "height": [480] * m, "fx": [500.0] * m, "fy": [500.0] * m,
        "cx": [320.0] * m, "cy": [240.0] * m, "rgb_format": ["png"] * m, "rgb": [b""] * m,
        "depth_stamp_ns": [None] * m, "depth_mm": [None] * m, "odom_pose": [None] * m,
        "odom_source": [None] * m, "blur_score": [None] * m, "fingerprint": ["f"] * m,
    }
    spec = schemas.get_spec("frames").arrow_schema
    frames = pa.table({f.name: pa.array(cols[f.name], type=f.type) for f in spec})
    truth = np.stack([world_t_lidar(ns * 1e-9) @ np.linalg.inv(CAMERA_T_LIDAR) for ns in frame_ns])
    return (schemas.validate("frames", frames), schemas.validate("scans", scans), truth)


@pytest.fixture(scope="module")
def sim() -> tuple[pa.Table, pa.Table, np.ndarray]:
    return synthetic_log()


def test_auto_uses_lidar_and_tracks_the_camera(sim: tuple[pa.Table, pa.Table, np.ndarray]) -> None:
    frames, scans, truth = sim
    poses, report = estimate_poses(frames, scans, PoseConfig(), "fp")
    assert report.method == "kiss_icp_lidar" and report.n_frames == frames.num_rows
    assert set(poses.column("source").to_pylist()) == {"kiss_icp_lidar"}
    assert evaluate_ate(poses, truth) < 0.05
    # a level arc: snapped onto the plane of the arc, whose normal the turns give
    assert report.planar_snapped and report.planar_fit is not None
    assert report.planar_fit.normal_source == "rotation axes"
    assert abs(report.planar_fit.normal[1]) > 0.999  # the LiDAR's z axis is the camera's -y
    again, _ = estimate_poses(frames, scans, PoseConfig(), "fp")
    assert again.equals(poses)


def test_lidar_needs_extrinsic_and_covering_scans(
    sim: tuple[pa.Table, pa.Table, np.ndarray],
) -> None:
    frames, scans, _ = sim
    no_extrinsic = scans.set_column(
        scans.schema.get_field_index("t_camera_sensor"), "t_camera_sensor",
        pa.nulls(scans.num_rows, pa.list_(pa.float64(), 16)),
    )
    with pytest.raises(PoseError, match=r"room/arc.*t_camera_sensor"):
        estimate_poses(frames, no_extrinsic, PoseConfig(), "fp")
    with pytest.raises(PoseError, match="outside the LiDAR scans"):
        estimate_poses(frames, scans.slice(0, 20), PoseConfig(), "fp")


def spin_scans(rate: float, odometry_yaw_scale: float) -> tuple[pa.Table, np.ndarray]:
    """A LiDAR standing still for 2 s, spinning on the spot at ``rate`` rad/s for 1 s and still
    again (10 Hz scans), with odometry that over-reads the rotation by the scale given."""
    scene, dirs, rng = room_scene(), scan_directions(), np.random.default_rng(1)
    stamps = [i * 100_000_000 for i in range(45)]
    truth, clouds, odom = [], [], []
    for ns in stamps:
        yaw = rate * min(max(ns * 1e-9 - 2.0, 0.0), 1.0)
        pose = _yaw_pose(yaw, (0.6, 0.3, 1.1))
        clouds.append(scan(scene, dirs, pose, rng))
        truth.append(pose)
        odom.append(list(matrix_to_pose7(_yaw_pose(yaw * odometry_yaw_scale, (2.0, -1.0, 0.0)))))
    scans = pa.table(
        {"stamp_ns": stamps, "points": [c.tobytes() for c in clouds], "odom_pose": odom}
    )
    return scans, np.stack(truth)


def test_odometry_motion_is_each_scans_step_where_both_have_odometry() -> None:
    poses = [_yaw_pose(0.1 * i, (0.2 * i, 0.0, 0.0)) for i in range(4)]
    rows = [list(matrix_to_pose7(p)) for p in poses]
    rows[2] = None
    motion = odometry_motion(pa.table({"odom_pose": pa.array(rows, pa.list_(pa.float64(), 7))}))
    assert motion[0] is None and motion[2] is None and motion[3] is None
    assert motion[1] is not None
    np.testing.assert_allclose(motion[1], np.linalg.inv(poses[0]) @ poses[1], atol=1e-12)
    assert odometry_motion(pa.table({"stamp_ns": [0, 1]})) == [None, None]


def test_odometry_carries_kiss_icp_through_a_sudden_spin() -> None:
    """29 degrees a scan from a standstill: the constant-velocity start is that far off and
    KISS-ICP loses the track; started from odometry 3 % off in rotation it keeps it."""
    scans, truth = spin_scans(rate=5.0, odometry_yaw_scale=1.03)
    relative = np.linalg.inv(truth[0]) @ truth
    for prior in (False, True):
        _, poses, failed = lidar_trajectory(scans, PoseConfig(lidar_odometry_prior=prior))
        error = np.linalg.inv(relative) @ poses
        yaw_deg = np.degrees(np.abs(np.arctan2(error[:, 1, 0], error[:, 0, 0])))
        if prior:
            assert failed == 0 and yaw_deg.max() < 0.5
            assert np.linalg.norm(error[:, :3, 3], axis=1).max() < 0.03
        else:
            assert yaw_deg.max() > 10.0


def test_kiss_icp_on_real_kitti_scans() -> None:
    """Smoke test: consecutive KITTI HDL-64 scans give one plausible 10 Hz car step each."""
    folder = require_data("lidar", "kitti-nclt", "sample_data", "KITTI", "00", "velodyne")
    config = PoseConfig(lidar_voxel_size_m=1.0, lidar_max_range_m=100.0, max_step_translation_m=5.0)
    for pair in (("000094", "000095"), ("000198", "000199")):
        clouds = [np.fromfile(folder / f"{name}.bin", "<f4").reshape(-1, 4)[:, :3] for name in pair]
        scans = pa.table({"stamp_ns": [0, 100_000_000],
                          "points": [c.astype("<f4").tobytes() for c in clouds]})
        _, poses, failed = lidar_trajectory(scans, config)
        step = poses[1]
        assert failed == 0
        assert 0.05 < np.linalg.norm(step[:3, 3]) < 3.0  # 0.5-108 km/h
        assert abs(step[2, 3]) < 0.3  # the road is flat over one step
