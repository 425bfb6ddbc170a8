"""Pose benchmark on the 7-Scenes frames: ATE and speed of the camera-only estimators."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

import schemas
from tasks.frame_codec import encode_depth_mm
from tasks.poses.config import PoseConfig, PoseMethod
from tasks.poses.estimate import estimate_poses, evaluate_ate

F64 = NDArray[np.float64]
SEVENSCENES = "sevenscenes-redkitchen"
SEVENSCENES_HZ = 30
BENCH_METHODS: tuple[PoseMethod, ...] = ("rgbd_odometry", "kiss_icp_depth")


def sevenscenes_frames(folder: Path, n_frames: int) -> tuple[pa.Table, F64]:
    """A frames table of the first ``n_frames`` (without their poses) and the shipped poses."""
    rgb, depth, reference = [], [], []
    for i in range(n_frames):
        stem = folder / f"frame-{i:06d}"
        rgb.append(stem.with_suffix(".color.jpg").read_bytes())
        mm = cv2.imread(str(stem.with_suffix(".depth.png")), cv2.IMREAD_UNCHANGED)
        depth.append(encode_depth_mm(np.asarray(mm, dtype=np.uint16)))
        reference.append(np.loadtxt(stem.with_suffix(".pose.txt")))
    k = np.loadtxt(folder / "camera-intrinsics.txt")
    stamps = [i * 1_000_000_000 // SEVENSCENES_HZ for i in range(n_frames)]
    columns: dict[str, list[Any]] = {
        "robot_id": ["bench"] * n_frames, "env_id": ["7scenes"] * n_frames,
        "log_id": ["redkitchen"] * n_frames, "frame_idx": list(range(n_frames)),
        "stamp_ns": stamps, "camera_frame": ["camera"] * n_frames,
        "width": [640] * n_frames, "height": [480] * n_frames,
        "fx": [k[0, 0]] * n_frames, "fy": [k[1, 1]] * n_frames,
        "cx": [k[0, 2]] * n_frames, "cy": [k[1, 2]] * n_frames,
        "rgb_format": ["jpeg"] * n_frames, "rgb": rgb,
        "depth_stamp_ns": stamps, "depth_mm": depth,
        "odom_pose": [None] * n_frames, "odom_source": [None] * n_frames,
        "blur_score": [None] * n_frames, "fingerprint": ["bench"] * n_frames,
    }
    spec = schemas.get_spec("frames").arrow_schema
    table = pa.table({f.name: pa.array(columns[f.name], type=f.type) for f in spec})
    return schemas.validate("frames", table), np.stack(reference)


def empty_scans() -> pa.Table:
    return schemas.get_spec("scans").arrow_schema.empty_table()


def bench_poses(data_root: Path, n_frames: int = 600) -> dict[str, dict[str, float | int]]:
    """{method: {"ate_m", "frames_per_s", "n_frames", "n_failed_steps"}} on 7-Scenes redkitchen."""
    frames, reference = sevenscenes_frames(Path(data_root) / SEVENSCENES, n_frames)
    out: dict[str, dict[str, float | int]] = {}
    for method in BENCH_METHODS:
        poses, report = estimate_poses(frames, empty_scans(), PoseConfig(method=method), "bench")
        report = replace(report, ate_m=evaluate_ate(poses, reference))
        out[method] = {"ate_m": round(report.ate_m or 0.0, 4), "frames_per_s": report.frames_per_s,
                       "n_frames": report.n_frames, "n_failed_steps": report.n_failed_steps}
    return out
