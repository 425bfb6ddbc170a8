"""Segment every frame of a log into object candidates: the ``segments`` table."""

from __future__ import annotations

import pyarrow as pa
from tqdm import tqdm

from tasks.frame_codec import Frame, iter_frames
from tasks.ordered_map import ordered_map
from tasks.segment.config import SegmentConfig
from tasks.segment.labels_io import labels_to_png
from tasks.segment.segmenter import Segmenter

#: Pose sources whose world frame has z pointing up (ROS REP 103 odometry/TF, a level LiDAR).
Z_UP_SOURCES = frozenset({"tf", "odometry", "kiss_icp_lidar"})


def world_is_z_up(poses: pa.Table) -> bool:
    sources = set(poses.column("source").to_pylist()) if poses.num_rows else set()
    return bool(sources) and sources <= Z_UP_SOURCES


def segment_log(
    frames: pa.Table,
    poses: pa.Table,
    config: SegmentConfig,
    fingerprint: str,
    deblur: str = "none",
    rgb_override: dict[int, bytes] | None = None,
    threads: int = 2,
    progress: bool = False,
) -> pa.Table:
    """One row per frame with its uint16 label PNG; uses the poses for gravity when z is up."""
    cfg = config.model_copy(update={"world_z_up": config.world_z_up and world_is_z_up(poses)})
    segmenter = Segmenter(cfg)

    def run(frame: Frame) -> tuple[int, int, bytes]:
        pose = frame.camera_to_world if cfg.world_z_up else None
        labels = segmenter(frame.rgb, frame.depth_m, frame.intrinsics, pose)
        # Encoded in the worker: PNG encoding releases the GIL, so it overlaps the other frames.
        return frame.frame_idx, int(labels.max(initial=0)), labels_to_png(labels)

    # The geometric method works at 1/downscale: decoding the colour image there is cheaper.
    reduce = cfg.downscale if cfg.method == "geometric" and cfg.downscale in (2, 4, 8) else 1
    stream = iter_frames(frames, poses, rgb_override=rgb_override, rgb_reduce=reduce)
    rows = list(
        tqdm(
            ordered_map(run, stream, threads=threads),
            total=frames.num_rows,
            disable=not progress,
            desc="segment",
            unit="frame",
        )
    )
    keys = frames.slice(0, 1).select(["robot_id", "env_id", "log_id"]).to_pylist()
    n = len(rows)
    key = keys[0] if keys else {"robot_id": "", "env_id": "", "log_id": ""}
    return pa.table(
        {
            "robot_id": [key["robot_id"]] * n,
            "env_id": [key["env_id"]] * n,
            "log_id": [key["log_id"]] * n,
            "deblur": [deblur] * n,
            "frame_idx": [r[0] for r in rows],
            "n_segments": [r[1] for r in rows],
            "labels_png": [r[2] for r in rows],
            "fingerprint": [fingerprint] * n,
        }
    )
