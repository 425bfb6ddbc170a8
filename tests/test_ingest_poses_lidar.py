"""Camera poses from odometry composed with static TF, the TF buffer, and LiDAR scans."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from ingest_fixtures import BAGS, SEVENSCENES, require, sevenscenes_frame
from rosbags.highlevel import AnyReader

from tasks.ingest import IngestError, IngestOptions, LogMeta, ingest_log
from tasks.ingest.tfbuffer import TfBuffer
from tasks.logs.decode import pointcloud_xyz
from tasks.logs.fixtures import DEPTH_TOPIC, RGB_TOPIC
from tasks.logs.typestores import typestore_for
from tasks.logs.writer import LogWriter
from tasks.transforms import matrix_to_pose7, pose7_to_matrix, quat_to_matrix

META = LogMeta("robot1", "kitchen", "log1")
T0 = 1_700_000_000_000_000_000
CAMERA = "camera_rgb_optical_frame"


def _yaw(deg: float) -> np.ndarray:
    m = np.eye(4)
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def _base_pose(t_s: float) -> np.ndarray:
    """Constant velocity and yaw rate: interpolation between samples is exact."""
    m = _yaw(30.0 * t_s)
    m[:3, 3] = (0.5 * t_s, 0.2 * t_s, 0.0)
    return m


BASE_T_CAMERA = np.array([[0, 0, 1, 0.1], [-1, 0, 0, 0.0], [0, -1, 0, 0.8], [0, 0, 0, 1.0]])
CAMERA_T_LIDAR = np.array([[1, 0, 0, 0.05], [0, 0, -1, -0.2], [0, 1, 0, 0.0], [0, 0, 0, 1.0]])


def _embag_clouds() -> list[object]:
    bag = require(BAGS / "embag_test.bag")
    with AnyReader([bag], default_typestore=typestore_for(True)) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/PointCloud2"]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


def test_real_luminar_cloud_decodes_at_its_field_offsets() -> None:
    clouds = _embag_clouds()
    assert len(clouds) == 5
    msg = clouds[0]
    assert msg.point_step == 32  # type: ignore[attr-defined]
    xyz = pointcloud_xyz(msg)
    raw = bytes(msg.data)  # type: ignore[attr-defined]
    offsets = {f.name: f.offset for f in msg.fields}  # type: ignore[attr-defined]
    naive = np.array([[struct.unpack_from("<f", raw, i * 32 + offsets[a])[0] for a in "xyz"]
                      for i in range(msg.width * msg.height)], dtype=np.float32)  # type: ignore[attr-defined]
    naive = naive[np.isfinite(naive).all(axis=1)]
    assert len(xyz) > 30_000
    assert np.array_equal(xyz, naive)
    assert 5 < float(np.median(np.linalg.norm(xyz, axis=1))) < 250


def test_cloud_with_padding_float64_and_nan_points() -> None:
    store = typestore_for(False)
    field = store.types["sensor_msgs/msg/PointField"]
    pts = np.array([[1, 2, 3], [np.nan, 0, 0], [4, 5, np.inf], [7, 8, 9]], dtype=np.float64)
    rec = np.zeros(4, dtype=[("i", "<u2"), ("z", "<f8"), ("pad", "u1", 6), ("x", "<f8"),
                             ("y", "<f8")])
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    rows = np.zeros((2, rec.itemsize * 2 + 8), dtype=np.uint8)  # two rows with 8 padding bytes
    rows[:, : rec.itemsize * 2] = rec.view(np.uint8).reshape(2, -1)
    offsets = {n: rec.dtype.fields[n][1] for n in ("x", "y", "z")}  # type: ignore[index]
    msg = store.types["sensor_msgs/msg/PointCloud2"](
        header=None, height=2, width=2,
        fields=[field(name=n, offset=o, datatype=8, count=1) for n, o in offsets.items()],
        is_bigendian=False, point_step=rec.itemsize, row_step=rows.shape[1],
        data=rows.reshape(-1), is_dense=False)
    assert np.array_equal(pointcloud_xyz(msg), np.array([[1, 2, 3], [7, 8, 9]], np.float32))


@pytest.fixture(scope="module")
def odom_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """RGB-D at 30 Hz, odometry odom->base_link at 10 Hz, static base_link->camera and
    camera->lidar, and a downsampled real Luminar cloud every 100 ms."""
    require(SEVENSCENES)
    clouds = [pointcloud_xyz(m)[::50] for m in _embag_clouds()]
    _, bgr, depth, _ = sevenscenes_frame(0)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    path = tmp_path_factory.mktemp("odom") / "odom.bag"
    with LogWriter(path, "ros1") as log:
        log.tf(T0, [("base_link", CAMERA, BASE_T_CAMERA), (CAMERA, "lidar", CAMERA_T_LIDAR)],
               static=True)
        for i in range(11):
            t = T0 + i * 100_000_000
            log.odometry("/odom", t, "odom", "base_link", _base_pose(i * 0.1))
            log.pointcloud("/lidar/points", t, "lidar", clouds[i % len(clouds)])
        for i in range(30):
            t = T0 + i * 1_000_000_000 // 30
            log.camera_info("/camera/rgb/camera_info", t, CAMERA, 640, 480, 585, 585, 320, 240)
            log.image(RGB_TOPIC, t, CAMERA, rgb)
            log.depth(DEPTH_TOPIC, t, CAMERA, depth)
    return path


def test_odometry_composed_with_static_camera_tf(odom_bag: Path) -> None:
    result = ingest_log(odom_bag, META, IngestOptions(), "fp")
    frames = result.frames
    assert frames.num_rows == 30
    assert result.report.pose_source == "odometry"
    assert set(frames["odom_source"].to_pylist()) == {"odometry"}
    for stamp, pose in zip(frames["stamp_ns"].to_pylist(), frames["odom_pose"].to_pylist(),
                           strict=True):
        want = _base_pose((stamp - T0) * 1e-9) @ BASE_T_CAMERA
        # 1e-6: tasks.transforms.slerp blends linearly below 1.8 degrees (here 3 degrees per step)
        assert np.abs(pose7_to_matrix(pose) - want).max() < 1e-6


def test_scans_carry_points_the_static_camera_lidar_transform_and_odometry(odom_bag: Path) -> None:
    clouds = [pointcloud_xyz(m)[::50] for m in _embag_clouds()]
    scans = ingest_log(odom_bag, META, IngestOptions(), "fp").scans
    assert scans.num_rows == 11
    assert scans["sensor_frame"].unique().to_pylist() == ["lidar"]
    assert scans["stamp_ns"].to_pylist() == [T0 + i * 100_000_000 for i in range(11)]
    for i, (n, points, t) in enumerate(zip(scans["n_points"].to_pylist(),
                                           scans["points"].to_pylist(),
                                           scans["t_camera_sensor"].to_pylist(), strict=True)):
        xyz = np.frombuffer(points, dtype="<f4").reshape(-1, 3)
        assert n == len(xyz) and np.array_equal(xyz, clouds[i % len(clouds)])
        assert np.allclose(np.reshape(t, (4, 4)), CAMERA_T_LIDAR, atol=1e-12)
    for stamp, pose in zip(scans["stamp_ns"].to_pylist(), scans["odom_pose"].to_pylist(),
                           strict=True):
        want = _base_pose((stamp - T0) * 1e-9) @ BASE_T_CAMERA @ CAMERA_T_LIDAR
        assert np.abs(pose7_to_matrix(pose) - want).max() < 1e-9  # odometry at the scan's stamp


def test_max_frames_limits_scans_to_the_frames_time_span(odom_bag: Path) -> None:
    result = ingest_log(odom_bag, META, IngestOptions(max_frames=6), "fp")
    assert result.frames.num_rows == 6  # up to 166.7 ms: scans at 0, 100 ms and (tolerance) 200
    assert result.scans["stamp_ns"].to_pylist() == [T0, T0 + 100_000_000, T0 + 200_000_000]


def test_camera_frame_outside_the_tree_gives_null_poses(odom_bag: Path) -> None:
    result = ingest_log(odom_bag, META, IngestOptions(camera_frame="elsewhere"), "fp")
    assert result.frames["odom_pose"].null_count == 30
    assert result.scans["odom_pose"].null_count == result.scans.num_rows
    assert result.report.skipped == {"no_pose_camera_frame_not_in_tf_tree": 30}
    assert result.report.pose_source is None


def test_world_frame_must_be_in_the_tree(odom_bag: Path) -> None:
    with pytest.raises(IngestError, match=r"world frame map is not in the TF tree .*'odom'"):
        ingest_log(odom_bag, META, IngestOptions(world_frame="map"), "fp")
    result = ingest_log(odom_bag, META, IngestOptions(world_frame="base_link", max_frames=2), "fp")
    assert np.allclose(pose7_to_matrix(result.frames["odom_pose"][1].as_py()), BASE_T_CAMERA)


def test_tf_buffer_interpolates_and_respects_tolerance() -> None:
    tf = TfBuffer()
    tf.add("/map", "odom", 0, matrix_to_pose7(np.eye(4)), "static")
    for i, deg in enumerate((0.0, 90.0)):
        m = _yaw(deg)
        m[0, 3] = 2.0 * i
        tf.add("odom", "base", i * 1_000_000_000, matrix_to_pose7(m), "tf")
    mid = tf.lookup("map", "base", 500_000_000, tolerance_ns=600_000_000)
    assert mid is not None
    assert np.allclose(mid[0][:3, 3], (1.0, 0.0, 0.0))
    assert np.allclose(mid[0][:3, :3], quat_to_matrix(0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)))
    assert mid[1] == {"static", "tf"}
    assert tf.lookup("map", "base", 500_000_000, tolerance_ns=100_000_000) is None
    assert tf.lookup("map", "base", 1_050_000_000, tolerance_ns=100_000_000) is not None
    assert tf.lookup("base", "map", 0, tolerance_ns=1, static_only=True) is None
    assert tf.lookup("map", "elsewhere", 0, tolerance_ns=1) is None
    assert tf.root("base") == "map"
