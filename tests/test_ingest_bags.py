"""Ingest of 7-Scenes frames written as ROS1, ROS2 (.db3) and MCAP logs reproduces the source."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ingest_fixtures import N_FRAMES, SEVENSCENES, decode, require, sevenscenes_frame

from schemas.tables import validate
from tasks.frame_codec import decode_depth_mm
from tasks.ingest import IngestOptions, IngestResult, LogMeta, detect_log_kind, ingest_log
from tasks.logs.fixtures import CAMERA_FRAME, DEFAULT_START_NS, sevenscenes_to_log
from tasks.logs.folders import sevenscenes_stamp_ns
from tasks.transforms import matrix_to_pose7, pose7_to_matrix

META = LogMeta("robot1", "kitchen", "log1")
NAMES = {"ros1": "raw.bag", "ros2": "raw_db3", "mcap": "raw_mcap"}


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    src = require(SEVENSCENES)
    root = tmp_path_factory.mktemp("bags")
    out = {fmt: sevenscenes_to_log(src, root / name, fmt, with_tf=True, n_frames=N_FRAMES)  # type: ignore[arg-type]
           for fmt, name in NAMES.items()}
    out["ros1_compressed"] = sevenscenes_to_log(
        src, root / "compressed.bag", "ros1", with_tf=True, n_frames=N_FRAMES, compressed=True)
    out["mcap_compressed"] = sevenscenes_to_log(
        src, root / "compressed_mcap", "mcap", with_tf=False, n_frames=N_FRAMES, compressed=True)
    return out


def _ingest(path: Path, **options: object) -> IngestResult:
    return ingest_log(path, META, IngestOptions(**options), fingerprint="fp1")  # type: ignore[arg-type]


def _check_stamps_and_depth(result: IngestResult) -> None:
    frames = result.frames
    assert frames.num_rows == N_FRAMES
    assert frames["frame_idx"].to_pylist() == list(range(N_FRAMES))
    want = [DEFAULT_START_NS + sevenscenes_stamp_ns(i) for i in range(N_FRAMES)]
    assert frames["stamp_ns"].to_pylist() == want
    assert frames["depth_stamp_ns"].to_pylist() == want
    for i, data in enumerate(frames["depth_mm"].to_pylist()):
        assert np.array_equal(decode_depth_mm(data, (480, 640)), sevenscenes_frame(i)[2])
    validate("frames", frames)


@pytest.mark.parametrize("fmt", list(NAMES))
def test_raw_log_round_trips_pixels_depth_and_tf_poses(logs: dict[str, Path], fmt: str) -> None:
    """Poses compare as (x, y, z, quaternion), the form TF carries: the shipped rotation
    matrices are orthonormal only to about 5e-5."""
    result = _ingest(logs[fmt])
    assert result.report.log_kind == fmt
    _check_stamps_and_depth(result)
    frames = result.frames
    assert set(frames["rgb_format"].to_pylist()) == {"png"}
    assert set(frames["camera_frame"].to_pylist()) == {CAMERA_FRAME}
    assert frames["fx"].to_pylist() == [585.0] * N_FRAMES
    for i, (rgb, pose) in enumerate(zip(frames["rgb"].to_pylist(),
                                        frames["odom_pose"].to_pylist(), strict=True)):
        _, bgr, _, shipped = sevenscenes_frame(i)
        assert np.array_equal(decode(rgb), bgr)
        assert np.allclose(pose, matrix_to_pose7(shipped), rtol=0, atol=1e-6)
        assert np.allclose(pose7_to_matrix(pose)[:3, 3], shipped[:3, 3], rtol=0, atol=1e-9)
    assert set(frames["odom_source"].to_pylist()) == {"tf"}
    assert result.report.pose_source == "tf"
    assert result.report.topics["rgb"] == "/camera/rgb/image_raw"
    assert result.report.skipped == {}
    assert frames["robot_id"].unique().to_pylist() == ["robot1"]
    assert frames["fingerprint"].unique().to_pylist() == ["fp1"]


@pytest.mark.parametrize("kind", ["ros1_compressed", "mcap_compressed"])
def test_compressed_log_passes_jpeg_bytes_through(logs: dict[str, Path], kind: str) -> None:
    result = _ingest(logs[kind])
    _check_stamps_and_depth(result)
    frames = result.frames
    assert set(frames["rgb_format"].to_pylist()) == {"jpeg"}
    for i, rgb in enumerate(frames["rgb"].to_pylist()):
        assert rgb == sevenscenes_frame(i)[0]
    assert frames["width"].to_pylist() == [640] * N_FRAMES
    assert all(b > 0 for b in frames["blur_score"].to_pylist())


def test_log_without_tf_has_null_poses(logs: dict[str, Path]) -> None:
    result = _ingest(logs["mcap_compressed"])
    assert result.frames["odom_pose"].null_count == N_FRAMES
    assert result.frames["odom_source"].null_count == N_FRAMES
    assert result.report.pose_source is None


def test_ros2_db3_file_itself_is_a_log(logs: dict[str, Path]) -> None:
    (db3,) = logs["ros2"].glob("*.db3")
    assert detect_log_kind(db3) == "ros2"
    result = _ingest(db3, max_frames=5)
    assert result.frames.num_rows == 5


def test_detects_every_kind(logs: dict[str, Path]) -> None:
    assert {k: detect_log_kind(p) for k, p in logs.items()} == {
        "ros1": "ros1", "ros2": "ros2", "mcap": "mcap", "ros1_compressed": "ros1",
        "mcap_compressed": "mcap"}
    assert detect_log_kind(SEVENSCENES) == "7scenes"


def test_stride_and_max_frames_pick_frames_by_index(logs: dict[str, Path]) -> None:
    result = _ingest(logs["ros1_compressed"], frame_stride=3, max_frames=4)
    assert result.frames["frame_idx"].to_pylist() == [0, 3, 6, 9]
    assert result.frames["rgb"][3].as_py() == sevenscenes_frame(9)[0]
    assert result.report.n_rgb == N_FRAMES
    assert result.report.n_frames == 4
