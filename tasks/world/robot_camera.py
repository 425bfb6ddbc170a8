"""Robot RGB-D frames: sub-frame motion blur, exposure drift, sensor noise, JPEG, depth noise."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.crops.boxes import boxes_from_block_mask
from tasks.world.camera_effects import (
    add_sensor_noise,
    apply_exposure,
    decode_jpeg,
    depth_holes,
    depth_noise,
    depth_to_mm,
    encode_jpeg,
    to_uint8,
)
from tasks.world.config import CameraEffects, WorldConfig
from tasks.world.render import Renderer, camera_rays, intrinsics
from tasks.world.shapes import rot_x, translation
from tasks.world.trajectory import Trajectory

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]
U16 = NDArray[np.uint16]

CAMERA_HEIGHT_M = 1.0
CAMERA_PITCH_RAD = np.deg2rad(10.0)  # tilted down a little to see table tops
LIDAR_HEIGHT_M = 0.45


def base_t_camera() -> F64:
    """base_link -> camera optical frame (z forward, x right, y down)."""
    optical = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=np.float64)
    # pitch down about the optical x axis (a positive angle tilts the view towards the floor)
    return np.asarray(translation(0.12, 0.0, CAMERA_HEIGHT_M) @ optical @ rot_x(-CAMERA_PITCH_RAD))


def base_t_lidar() -> F64:
    return np.asarray(translation(0.0, 0.0, LIDAR_HEIGHT_M), dtype=np.float64)


@dataclass
class RobotFrame:
    index: int
    rgb: U8  # after all effects (decoded from the JPEG when jpeg is on)
    jpeg: bytes | None
    depth_mm: U16
    instance: NDArray[np.int32]  # object id per pixel at the frame's stamp, -1 background
    world_t_camera: F64
    pixel_counts: NDArray[np.int64]  # visible pixels per object id


class RobotCamera:
    def __init__(
        self,
        cfg: WorldConfig,
        effects: CameraEffects,
        traj: Trajectory,
        gains: F32,
        wbs: F32,
        seed: int,
    ) -> None:
        self.cfg, self.effects, self.traj = cfg, effects, traj
        self.k = intrinsics(cfg.fx, cfg.fy, cfg.cx, cfg.cy)
        self.rays = camera_rays(self.k, cfg.width, cfg.height)
        # sub-frames away from the stamp are smeared anyway: render them at half resolution
        self.k_half = intrinsics(cfg.fx / 2, cfg.fy / 2, (cfg.cx - 0.5) / 2, (cfg.cy - 0.5) / 2)
        self.rays_half = camera_rays(self.k_half, cfg.width // 2, cfg.height // 2)
        self.gains, self.wbs, self.seed = gains, wbs, seed
        self.mount = base_t_camera()

    def stamp_s(self, index: int) -> float:
        return index / self.cfg.camera_hz

    def pose(self, t: float) -> F64:
        return np.asarray(self.traj.base_pose(t) @ self.mount, dtype=np.float64)

    def render(self, renderer: Renderer, index: int, n_objects: int) -> RobotFrame:
        cfg, fx = self.cfg, self.effects
        rng = np.random.default_rng([self.seed, 10, index])
        t = self.stamp_s(index)
        n = cfg.blur_subframes if fx.motion_blur else 1
        offsets = np.linspace(-0.5, 0.5, n) * cfg.exposure_s if n > 1 else np.zeros(1)
        centre = renderer.render(
            self.k, self.pose(t), cfg.width, cfg.height, bilinear=False, rays=self.rays
        )
        rgb = centre.rgb.copy()
        for off in offsets[offsets != 0.0]:
            half = renderer.render(
                self.k_half,
                self.pose(t + off),
                cfg.width // 2,
                cfg.height // 2,
                bilinear=False,
                rays=self.rays_half,
            )
            rgb += cv2.resize(half.rgb, (cfg.width, cfg.height), interpolation=cv2.INTER_LINEAR)
        rgb /= 1 + int(np.count_nonzero(offsets))
        if fx.exposure_error:
            rgb = apply_exposure(rgb, float(self.gains[index]), self.wbs[index])
        if fx.sensor_noise:
            rgb = add_sensor_noise(rgb, rng)
        img = to_uint8(rgb)
        jpeg = None
        if fx.jpeg:
            jpeg = encode_jpeg(img, cfg.jpeg_quality)
            img = decode_jpeg(jpeg)
        z = depth_noise(centre.depth, rng) if fx.depth_noise else centre.depth
        z = np.where(np.isfinite(centre.depth), z, np.inf).astype(np.float32)
        holes = depth_holes(centre.depth, rng) if fx.depth_holes else None
        counts = np.bincount(centre.instance.reshape(-1) + 1, minlength=n_objects + 1)[1:]
        return RobotFrame(
            index,
            img,
            jpeg,
            depth_to_mm(z, holes),
            centre.instance,
            self.pose(t),
            counts.astype(np.int64),
        )

    def crop_size_views(
        self, renderer: Renderer, n_frames: int, n_objects: int, factor: int = 8
    ) -> NDArray[np.int64]:
        """Per object, the frames whose box of it passes the crop size rule, measured on a
        render at 1/factor resolution (to choose targets before the full frames exist)."""
        cfg = self.cfg
        w, h = cfg.width // factor, cfg.height // factor
        k = intrinsics(cfg.fx / factor, cfg.fy / factor, cfg.cx / factor, cfg.cy / factor)
        rays = camera_rays(k, w, h)
        out = np.zeros(n_objects, np.int64)
        for i in range(n_frames):
            inst = renderer.render(k, self.pose(self.stamp_s(i)), w, h, rays=rays).instance
            boxes = boxes_from_block_mask(
                inst + 1, factor, cfg.width, cfg.height, cfg.crop_min_side_px,
                cfg.crop_min_area_px,
            )
            for b in boxes:
                out[b.instance_id - 1] += 1
        return out
