"""Settings of the poses stage and the error it raises."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

PoseMethod = Literal["auto", "odometry", "kiss_icp_lidar", "kiss_icp_depth", "rgbd_odometry"]
RgbdMethod = Literal["hybrid", "point_to_plane", "intensity"]
PlanarMode = Literal["auto", "on", "off"]


class PoseError(Exception):
    """Poses cannot be estimated for a log; the message names the log and the problem."""


class PoseConfig(BaseModel):
    """How camera poses are obtained; defaults measured on 7-Scenes (tasks/poses/bench.py)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    method: PoseMethod = Field(
        default="auto",
        description="'auto': odom_pose when it covers every frame, else KISS-ICP on LiDAR scans "
        "when the log has scans, else RGB-D odometry.",
    )
    odom_max_gap_s: float = Field(
        default=0.5, gt=0,
        description="Frames without odom_pose lying between two frames that have one, at most "
        "this far apart in time, get an interpolated pose; longer or unbracketed gaps make "
        "'odometry' fail and 'auto' fall through to the estimators.",
    )

    rgbd_method: RgbdMethod = Field(
        default="hybrid",
        description="Open3D RGB-D odometry residual (hybrid = photometric + geometric)."
    )
    rgbd_image_scale: float = Field(
        default=0.5, gt=0, le=1,
        description="Images are resized by this factor before tracking; 0.5 was both faster "
        "(about 40 vs 17 frames/s) and as accurate as full 640x480 on 7-Scenes.",
    )
    rgbd_iterations: tuple[int, ...] = Field(
        default=(10, 5, 3), min_length=1,
        description="Gauss-Newton iterations per pyramid level, coarsest level first.",
    )
    rgbd_depth_max_m: float = Field(
        default=3.5, gt=0, description="Depth readings beyond this are unused."
    )
    rgbd_depth_diff_m: float = Field(
        default=0.07, gt=0, description="Largest depth difference of a valid correspondence."
    )
    rgbd_keyframe_translation_m: float = Field(
        default=0.05, gt=0,
        description="Frames are tracked against a keyframe, replaced once the camera has moved "
        "this far from it (keyframe-to-frame drifted 4.0 cm over 600 frames, frame-to-frame 6.1).",
    )
    rgbd_keyframe_rotation_deg: float = Field(
        default=5.0, gt=0, description="... or turned this far from it."
    )
    rgbd_min_fitness: float = Field(
        default=0.1, ge=0, le=1,
        description="A step whose share of valid correspondences is below this counts as failed.",
    )
    max_step_translation_m: float = Field(
        default=0.3, gt=0,
        description="A frame-to-frame motion larger than this counts as failed (both estimators).",
    )

    depth_stride: int = Field(
        default=4, ge=1,
        description="KISS-ICP on depth: back-project every n-th pixel in each direction."
    )
    depth_voxel_size_m: float = Field(
        default=0.1, gt=0, description="KISS-ICP on depth: map voxel size."
    )
    depth_max_range_m: float = Field(
        default=4.0, gt=0, description="KISS-ICP on depth: max point range."
    )
    depth_min_range_m: float = Field(
        default=0.2, ge=0, description="KISS-ICP on depth: min point range."
    )

    lidar_voxel_size_m: float = Field(
        default=0.25, gt=0, description="KISS-ICP on LiDAR: map voxel size."
    )
    lidar_max_range_m: float = Field(
        default=50.0, gt=0, description="KISS-ICP on LiDAR: max point range."
    )
    lidar_min_range_m: float = Field(
        default=0.3, ge=0, description="KISS-ICP on LiDAR: min point range."
    )
    lidar_max_extrapolation_s: float = Field(
        default=0.2, ge=0,
        description="Frames this far before the first or after the last scan take that scan's "
        "pose; frames further out are an error.",
    )
    lidar_odometry_prior: bool = Field(
        default=False,
        description="KISS-ICP on LiDAR starts each scan's registration from the motion the "
        "log's odometry measured since the scan before (where both have an odometry pose), "
        "instead of its constant-velocity prediction. Better poses and maps on the demo worlds, "
        "off by default because the demo's retrieval did not follow (see README, Poses).",
    )
    kiss_fixed_threshold_m: float | None = Field(
        default=None, gt=0,
        description="KISS-ICP correspondence threshold; None uses its adaptive threshold.",
    )
    planar: PlanarMode = Field(
        default="auto",
        description="Snap an estimated trajectory onto planar motion (a wheeled robot on one "
        "floor; see tasks/poses/planar.py): 'auto' for a KISS-ICP LiDAR track that travelled "
        "planar_min_travel_m and is within planar_max_offset_m and planar_max_tilt_deg of "
        "planar motion already (a handheld sensor is not), 'on' for any estimated track, "
        "'off' never. "
        "The floor normal is the odometry frame's z axis when the log has odometry, else the "
        "trajectory's common rotation axis. The log's own poses ('odometry') are never changed.",
    )
    planar_min_travel_m: float = Field(
        default=1.0, ge=0,
        description="'auto' snaps only tracks at least this long (a short clip looks planar "
        "whatever carries the sensor).",
    )
    planar_max_offset_m: float = Field(
        default=0.1, gt=0,
        description="'auto' snaps only when no camera position is further than this from the "
        "plane of motion.",
    )
    planar_max_tilt_deg: float = Field(
        default=3.0, gt=0,
        description="... and 95 % of the poses lose less than this rotation when snapped.",
    )
    threads: int = Field(
        default=1, ge=1,
        description="CPU threads for RGB-D odometry and KISS-ICP. More are faster, but both then "
        "sum their parallel reductions in varying order and results change run to run.",
    )
