"""7-Scenes and TUM frame folders: files pass through, stamps, depth scale and poses are right."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from ingest_fixtures import RGBD_FORMATS, SEVENSCENES, decode, require, sevenscenes_frame

from tasks.frame_codec import decode_depth_mm
from tasks.ingest import IngestOptions, LogMeta, detect_log_kind, ingest_log
from tasks.logs.folders import TUM_FREIBURG1_INTRINSICS
from tasks.transforms import matrix_to_pose7, pose7_to_matrix

META = LogMeta("robot1", "kitchen", "log1")


def test_sevenscenes_folder_keeps_jpeg_bytes_and_depth_values_with_dataset_poses() -> None:
    src = require(SEVENSCENES)
    result = ingest_log(src, META, IngestOptions(max_frames=20), "fp")
    frames = result.frames
    assert result.report.log_kind == "7scenes"
    assert result.report.n_rgb == 600
    assert frames["frame_idx"].to_pylist() == list(range(20))
    assert frames["stamp_ns"].to_pylist() == [i * 1_000_000_000 // 30 for i in range(20)]
    assert set(frames["odom_source"].to_pylist()) == {"dataset"}
    assert set(frames["rgb_format"].to_pylist()) == {"jpeg"}
    for i in range(20):
        jpeg, _, depth, pose = sevenscenes_frame(i)
        assert frames["rgb"][i].as_py() == jpeg
        stored = decode_depth_mm(frames["depth_mm"][i].as_py(), (480, 640))
        assert stored.dtype == np.uint16 and np.array_equal(stored, depth)
        assert np.allclose(frames["odom_pose"][i].as_py(), matrix_to_pose7(pose), atol=1e-12)
    assert frames["fx"][0].as_py() == 585.0 and frames["cy"][0].as_py() == 240.0


def _tum_folder(root: Path, camera_json: bool) -> Path:
    """Three RGB frames at 10 Hz, depth 5 ms later for the first two only, and ground truth
    at 0 s and 1 s."""
    color, depth = require(RGBD_FORMATS / "TUM_color.png"), RGBD_FORMATS / "TUM_depth.png"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    rgb_lines, depth_lines = ["# color images"], ["# depth maps"]
    for i in range(3):
        stamp = f"1305031102.{i}00000"
        shutil.copy(color, root / "rgb" / f"{stamp}.png")
        rgb_lines.append(f"{stamp} rgb/{stamp}.png")
        if i < 2:
            dstamp = f"1305031102.{i}05000"
            shutil.copy(depth, root / "depth" / f"{dstamp}.png")
            depth_lines.append(f"{dstamp} depth/{dstamp}.png")
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (root / "groundtruth.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n"
        "1305031102.0000 0 0 0 0 0 0 1\n"
        "1305031103.0000 1 2 0 0 0 0.7071067811865476 0.7071067811865476\n")
    if camera_json:
        shutil.copy(RGBD_FORMATS / "camera_primesense.json", root / "camera.json")
    return root


def test_tum_folder_converts_depth_to_millimetres_and_interpolates_ground_truth(
    tmp_path: Path,
) -> None:
    folder = _tum_folder(tmp_path / "tum", camera_json=False)
    assert detect_log_kind(folder) == "tum"
    result = ingest_log(folder, META, IngestOptions(odom_tolerance_ms=600), "fp")
    frames = result.frames
    assert frames.num_rows == 2
    assert result.report.skipped == {"no_depth_within_tolerance": 1}
    assert frames["stamp_ns"].to_pylist() == [1305031102_000000000, 1305031102_100000000]
    assert frames["depth_stamp_ns"].to_pylist() == [1305031102_005000000, 1305031102_105000000]
    raw = decode((RGBD_FORMATS / "TUM_depth.png").read_bytes())
    assert raw.dtype == np.uint16
    mm = decode_depth_mm(frames["depth_mm"][0].as_py(), raw.shape)
    assert mm.dtype == np.uint16
    assert np.array_equal(mm, np.rint(raw / 5.0).astype(np.uint16))
    color = cv2.imread(str(RGBD_FORMATS / "TUM_color.png"), cv2.IMREAD_COLOR)
    assert np.array_equal(decode(frames["rgb"][1].as_py()), color)
    assert (frames["fx"][0].as_py(), frames["fy"][0].as_py(), frames["cx"][0].as_py(),
            frames["cy"][0].as_py()) == TUM_FREIBURG1_INTRINSICS
    second = pose7_to_matrix(frames["odom_pose"][1].as_py())
    assert np.allclose(second[:3, 3], (0.1, 0.2, 0.0))
    yaw = np.degrees(np.arctan2(second[1, 0], second[0, 0]))
    assert yaw == pytest.approx(9.0, abs=0.05)  # a tenth of the way to 90 degrees


def test_tum_intrinsics_from_camera_json_or_options(tmp_path: Path) -> None:
    folder = _tum_folder(tmp_path / "tum", camera_json=True)
    frames = ingest_log(folder, META, IngestOptions(), "fp").frames
    assert (frames["fx"][0].as_py(), frames["cx"][0].as_py()) == (525.0, 319.5)
    assert frames["odom_pose"].null_count == 0
    frames = ingest_log(folder, META, IngestOptions(intrinsics=(500, 501, 300, 200)), "fp").frames
    assert (frames["fy"][0].as_py(), frames["cy"][0].as_py()) == (501.0, 200.0)
    assert json.loads((folder / "camera.json").read_text())["width"] == 640
