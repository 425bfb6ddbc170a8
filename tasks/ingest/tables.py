"""Rows of the frames and scans tables, and the validated Arrow tables built from them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pyarrow as pa

from schemas.tables import get_spec, validate
from tasks.ingest.models import LogMeta
from tasks.logs.decode import EncodedRgb

Pose7 = tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class FrameRow:
    frame_idx: int
    stamp_ns: int
    camera_frame: str
    fx: float
    fy: float
    cx: float
    cy: float
    rgb: EncodedRgb
    depth_stamp_ns: int
    depth_mm: bytes  # tasks.frame_codec.encode_depth_mm
    pose: Pose7 | None
    pose_source: str | None


@dataclass(frozen=True)
class ScanRow:
    scan_idx: int
    stamp_ns: int
    sensor_frame: str
    n_points: int
    points: bytes  # float32 little-endian xyz
    t_camera_sensor: list[float] | None
    odom_pose: Pose7 | None


def _keys(meta: LogMeta, n: int, fingerprint: str) -> dict[str, list[Any]]:
    return {"robot_id": [meta.robot_id] * n, "env_id": [meta.env_id] * n,
            "log_id": [meta.log_id] * n, "fingerprint": [fingerprint] * n}


def frames_table(
    rows: list[FrameRow], meta: LogMeta, fingerprint: str, batch_rows: int = 128
) -> pa.Table:
    """The validated frames table, built ``batch_rows`` rows at a time: converting one list of
    every frame's image bytes made Arrow's builders hold about twice the images' size."""
    schema = get_spec("frames").arrow_schema
    batches = [
        _frames_batch(rows[i : i + batch_rows], meta, fingerprint, schema)
        for i in range(0, len(rows), batch_rows)
    ]
    return validate("frames", pa.Table.from_batches(batches, schema=schema))


def _frames_batch(
    rows: list[FrameRow], meta: LogMeta, fingerprint: str, schema: pa.Schema
) -> pa.RecordBatch:
    cols: dict[str, list[Any]] = {
        "frame_idx": [r.frame_idx for r in rows],
        "stamp_ns": [r.stamp_ns for r in rows],
        "camera_frame": [r.camera_frame for r in rows],
        "width": [r.rgb.width for r in rows],
        "height": [r.rgb.height for r in rows],
        "fx": [r.fx for r in rows], "fy": [r.fy for r in rows],
        "cx": [r.cx for r in rows], "cy": [r.cy for r in rows],
        "rgb_format": [r.rgb.fmt for r in rows],
        "rgb": [r.rgb.data for r in rows],
        "depth_stamp_ns": [r.depth_stamp_ns for r in rows],
        "depth_mm": [r.depth_mm for r in rows],
        "odom_pose": [list(r.pose) if r.pose is not None else None for r in rows],
        "odom_source": [r.pose_source if r.pose is not None else None for r in rows],
        "blur_score": [r.rgb.blur_score for r in rows],
        **_keys(meta, len(rows), fingerprint),
    }
    return pa.RecordBatch.from_arrays(
        [pa.array(cols[f.name], type=f.type) for f in schema], schema=schema
    )


def scans_table(rows: list[ScanRow], meta: LogMeta, fingerprint: str) -> pa.Table:
    schema = get_spec("scans").arrow_schema
    cols: dict[str, list[Any]] = {
        "scan_idx": [r.scan_idx for r in rows],
        "stamp_ns": [r.stamp_ns for r in rows],
        "sensor_frame": [r.sensor_frame for r in rows],
        "n_points": [r.n_points for r in rows],
        "points": [r.points for r in rows],
        "t_camera_sensor": [r.t_camera_sensor for r in rows],
        "odom_pose": [list(r.odom_pose) if r.odom_pose is not None else None for r in rows],
        **_keys(meta, len(rows), fingerprint),
    }
    table = pa.table({f.name: pa.array(cols[f.name], type=f.type) for f in schema})
    return validate("scans", table)


@dataclass(frozen=True)
class Ingested:
    """What a reader of one log kind hands back before the tables are built."""

    rows: list[FrameRow]
    scans: list[ScanRow]
    topics: dict[str, str | None]
    n_rgb: int
    skipped: dict[str, int]
    pose_source: str | None
