"""Keyframe-to-frame RGB-D odometry with Open3D (multi-scale, constant-velocity initialisation)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray
from tqdm import tqdm

from tasks.frame_codec import decode_rgb, rows_in_batches
from tasks.o3d import o3d
from tasks.poses.config import PoseConfig
from tasks.poses.frames_io import (
    Pinhole,
    camera_intrinsics,
    decode_depth,
    resize_rgbd,
)
from tasks.poses.steps import is_rigid, rotation_deg, translation_m

F64 = NDArray[np.float64]
RGBDImage = o3d.t.geometry.RGBDImage
Criteria = o3d.t.pipelines.odometry.OdometryConvergenceCriteria
_METHODS = {
    "hybrid": o3d.t.pipelines.odometry.Method.Hybrid,
    "point_to_plane": o3d.t.pipelines.odometry.Method.PointToPlane,
    "intensity": o3d.t.pipelines.odometry.Method.Intensity,
}


def _rgbd_images(frames: pa.Table, full: Pinhole, cam: Pinhole) -> Iterator[RGBDImage | None]:
    """Open3D RGBD images at the tracking resolution ``cam`` (frames are stored at ``full``);
    None for frames without usable images."""
    size = (cam.width, cam.height)
    for row in rows_in_batches(frames.select(["rgb", "depth_mm"])):
        depth = decode_depth(row["depth_mm"], full)
        try:
            rgb = decode_rgb(row["rgb"])
        except ValueError:
            rgb = None
        if depth is None or rgb is None or rgb.shape[:2] != depth.shape:
            yield None
            continue
        rgb, depth = resize_rgbd(rgb, depth, size)
        yield RGBDImage(
            o3d.t.geometry.Image(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rgb))),
            o3d.t.geometry.Image(o3d.core.Tensor.from_numpy(np.ascontiguousarray(depth))),
        )


@contextmanager
def _open3d_threads(n: int) -> Iterator[None]:
    before = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(n)
    try:
        yield
    finally:
        o3d.utility.set_max_threads(before)


def track_rgbd(frames: pa.Table, config: PoseConfig, progress: bool) -> tuple[F64, int]:
    """First-camera-to-camera poses (Nx4x4) of ``frames`` in order, and the failed-step count.

    Each frame is registered to the current keyframe from the constant-velocity guess; a failed
    step (exception, low fitness, implausible jump, no depth) keeps the guess and makes the frame
    (when it has images) the next keyframe, so one bad match does not poison the following ones.
    """
    full = camera_intrinsics(frames)
    cam = full.scaled(config.rgbd_image_scale)
    intrinsic = o3d.core.Tensor.from_numpy(cam.matrix())
    criteria = [Criteria(n) for n in config.rgbd_iterations]
    method = _METHODS[config.rgbd_method]
    n = frames.num_rows
    poses = np.tile(np.eye(4), (n, 1, 1))
    velocity = np.eye(4)
    keyframe: RGBDImage | None = None
    world_t_key = np.eye(4)
    failed = 0
    images = tqdm(
        _rgbd_images(frames, full, cam), total=n, desc="rgbd odometry", disable=not progress
    )
    with _open3d_threads(config.threads):
        for i, image in enumerate(images):
            if i == 0:
                keyframe = image
                continue
            guess = poses[i - 1] @ velocity
            key_t_cur = _register(
                image,
                keyframe,
                intrinsic,
                np.linalg.inv(world_t_key) @ guess,
                criteria,
                method,
                config,
            )
            pose = guess if key_t_cur is None else world_t_key @ key_t_cur
            step = np.linalg.inv(poses[i - 1]) @ pose
            if key_t_cur is None or translation_m(step) > config.max_step_translation_m:
                pose, step = guess, velocity
                failed += 1
                if image is not None:
                    keyframe, world_t_key = image, pose
            elif (
                translation_m(key_t_cur) > config.rgbd_keyframe_translation_m
                or rotation_deg(key_t_cur) > config.rgbd_keyframe_rotation_deg
            ):
                keyframe, world_t_key = image, pose
            poses[i], velocity = pose, step
    return poses, failed


def _register(
    source: RGBDImage | None,
    target: RGBDImage | None,
    intrinsic: o3d.core.Tensor,
    init: F64,
    criteria: Sequence[Criteria],
    method: o3d.t.pipelines.odometry.Method,
    config: PoseConfig,
) -> F64 | None:
    """target_T_source, or None when the images are missing or the match is not trustworthy."""
    if source is None or target is None:
        return None
    odometry = o3d.t.pipelines.odometry
    loss = odometry.OdometryLossParams(depth_outlier_trunc=config.rgbd_depth_diff_m)
    init_t = o3d.core.Tensor.from_numpy(np.ascontiguousarray(init))
    try:
        result = odometry.rgbd_odometry_multi_scale(
            source,
            target,
            intrinsic,
            init_t,
            1000.0,
            config.rgbd_depth_max_m,
            criteria,
            method,
            loss,
        )
    except RuntimeError:
        return None
    t = np.asarray(result.transformation.numpy(), dtype=np.float64)
    if result.fitness < config.rgbd_min_fitness or not is_rigid(t):
        return None
    return t
