"""Settings of the demo world; the full and small variants differ only in these numbers."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

EPOCH_NS = 1_700_000_000 * 1_000_000_000  # stamp of the first message


class CameraEffects(BaseModel):
    """One switch per robot-camera effect (phone photos never get these)."""

    model_config = ConfigDict(frozen=True)

    motion_blur: bool = True  # average sub-frames rendered along the path during the exposure
    sensor_noise: bool = True  # shot + read noise
    exposure_error: bool = True  # drifting gain and white balance
    jpeg: bool = True  # images travel as JPEG (CompressedImage topic)
    depth_noise: bool = True  # Kinect-like axial noise growing with distance squared
    depth_holes: bool = True  # no depth at edges, in blobs and beyond range


class WorldConfig(BaseModel):
    model_config = ConfigDict(frozen=True)

    n_objects: int = 145
    n_targets: int = 20
    # targets are drawn among objects that this many frames show at crop size (the crop
    # stage's rule: a box of >= 15 px a side and >= 1000 px), so every query is answerable
    target_min_crop_views: int = 5
    crop_min_side_px: int = 15
    crop_min_area_px: int = 1000
    duration_s: float = 120.0
    camera_hz: float = 5.0
    lidar_hz: float = 10.0
    odom_hz: float = 50.0
    width: int = 640
    height: int = 480
    fx: float = 580.0
    fy: float = 580.0
    cx: float = 320.0
    cy: float = 240.0
    exposure_s: float = 0.02
    blur_subframes: int = 3
    jpeg_quality: int = 70
    texture_size: int = 512
    lidar_azimuth_step_deg: float = 0.4
    train_photos: int = 5
    query_azimuths: int = 8
    query_heights: tuple[str, ...] = ("standing", "crouching")
    query_repeats: int = 2
    phone_width: int = 1280
    phone_height: int = 960
    phone_hfov_deg: float = 67.0
    phone_jpeg_quality: int = 92
    max_assets: int = 28

    @staticmethod
    def small() -> WorldConfig:
        """For unit tests: few frames and objects, 4 queries per target; LiDAR and odometry
        at the full robot's rates so poses can still be estimated."""
        return WorldConfig(
            n_objects=20,
            n_targets=3,
            target_min_crop_views=1,
            camera_hz=40 / 120,
            lidar_hz=10.0,  # as on the full robot: KISS-ICP needs scans close together
            odom_hz=50.0,
            train_photos=1,
            query_azimuths=2,
            query_heights=("standing",),
            max_assets=3,
            texture_size=256,
        )
