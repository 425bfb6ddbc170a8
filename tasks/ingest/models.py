"""Inputs and outputs of ingest: log identity, options (each one a CLI flag), report, result."""

from __future__ import annotations

from dataclasses import dataclass, field

import pyarrow as pa
from pydantic import BaseModel, ConfigDict, Field

from tasks.logs.topics import TopicOverrides


@dataclass(frozen=True)
class LogMeta:
    robot_id: str
    env_id: str
    log_id: str


class IngestOptions(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    rgb_topic: str | None = None
    depth_topic: str | None = None
    camera_info_topic: str | None = None
    odom_topic: str | None = None
    lidar_topic: str | None = None
    world_frame: str | None = Field(default=None, description="e.g. odom, map, world")
    camera_frame: str | None = None
    sync_tolerance_ms: float = Field(default=20.0, gt=0, description="RGB to depth")
    odom_tolerance_ms: float = Field(default=100.0, gt=0, description="RGB to pose samples")
    max_frames: int | None = Field(default=None, gt=0)
    frame_stride: int = Field(default=1, ge=1)
    intrinsics: tuple[float, float, float, float] | None = Field(
        default=None, description="fx, fy, cx, cy; overrides CameraInfo and folder intrinsics"
    )

    @property
    def sync_tolerance_ns(self) -> int:
        return round(self.sync_tolerance_ms * 1e6)

    @property
    def odom_tolerance_ns(self) -> int:
        return round(self.odom_tolerance_ms * 1e6)

    def topic_overrides(self) -> TopicOverrides:
        return TopicOverrides(
            rgb=self.rgb_topic, depth=self.depth_topic, camera_info=self.camera_info_topic,
            odom=self.odom_topic, lidar=self.lidar_topic,
        )


@dataclass
class IngestReport:
    log_kind: str  # 'ros1' | 'ros2' | 'mcap' | '7scenes' | 'tum'
    topics: dict[str, str | None]
    n_rgb: int
    n_frames: int
    n_scans: int
    skipped: dict[str, int] = field(default_factory=dict)
    pose_source: str | None = None
    wall_s: float = 0.0


@dataclass
class IngestResult:
    frames: pa.Table
    scans: pa.Table
    report: IngestReport
