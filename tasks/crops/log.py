"""Cut object crops from every frame of a log by ray-casting the instance map."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import pyarrow as pa
from pydantic import BaseModel, Field
from tqdm import tqdm

from tasks.crops.boxes import CropBox, boxes_from_block_mask, encode_jpeg, square_crop
from tasks.crops.select import crop_score
from tasks.frame_codec import Frame, iter_frames
from tasks.mapping.instance_map import InstanceMap
from tasks.mapping.render import renderer_for
from tasks.ordered_map import ordered_map


class CropConfig(BaseModel):
    """How masks become crops."""

    min_side_px: int = Field(15, ge=1, description="reject boxes with a shorter side (GOAT)")
    min_area_px: int = Field(1000, ge=1, description="reject boxes with a smaller area (GOAT)")
    depth_tolerance_m: float = Field(
        0.05, gt=0, description="map depth must agree with measured depth within this"
    )
    render_downsample: int = Field(2, ge=1, description="ray-cast at 1/n resolution")
    jpeg_quality: int = Field(90, ge=50, le=100)
    best_per_instance: int | None = Field(
        None, ge=1, description="keep only the n best crops per instance (visibility x sharpness)"
    )


@dataclass(frozen=True)
class _Cut:
    """One crop; it keeps the frame's index and stamp, not its images (a log's worth of
    decoded frames does not fit in memory)."""

    frame_idx: int
    stamp_ns: int
    box: CropBox
    blur: float
    jpeg: bytes


def _cut_frame(m: InstanceMap, frame: Frame, cfg: CropConfig) -> list[_Cut]:
    if frame.camera_to_world is None:
        return []
    h, w = frame.depth_m.shape
    f = cfg.render_downsample
    small = renderer_for(m).render(
        frame.intrinsics,
        w,
        h,
        frame.camera_to_world,
        frame.depth_m,
        cfg.depth_tolerance_m,
        f,
        upsample=False,
    )
    boxes = boxes_from_block_mask(small, f, w, h, cfg.min_side_px, cfg.min_area_px)
    if not boxes:
        return []
    # One Laplacian per frame; a crop's blur score is its variance inside the box.
    lap = cv2.Laplacian(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY), cv2.CV_32F)
    out = []
    for box in boxes:
        blur = float(lap[box.y0 : box.y1, box.x0 : box.x1].var())
        jpeg = encode_jpeg(square_crop(frame.rgb, box), cfg.jpeg_quality)
        out.append(_Cut(frame.frame_idx, frame.stamp_ns, box, blur, jpeg))
    return out


def crops_for_log(
    frames: pa.Table,
    poses: pa.Table,
    m: InstanceMap,
    config: CropConfig,
    map_version: str,
    fingerprint: str,
    deblur: str = "none",
    rgb_override: dict[int, bytes] | None = None,
    threads: int = 2,
    progress: bool = False,
) -> pa.Table:
    renderer_for(m)  # build the ray-casting scene once, before the worker threads share it
    cuts: list[_Cut] = []
    stream = iter_frames(frames, poses, rgb_override=rgb_override)
    results = ordered_map(lambda f: _cut_frame(m, f, config), stream, threads=threads)
    for found in tqdm(
        results, total=frames.num_rows, disable=not progress, desc="crops", unit="frame"
    ):
        cuts.extend(found)
    if config.best_per_instance is not None:
        cuts = _best(cuts, config.best_per_instance)
    keys = frames.slice(0, 1).select(["robot_id", "env_id", "log_id"]).to_pylist()
    key = keys[0] if keys else {"robot_id": "", "env_id": "", "log_id": ""}
    n = len(cuts)
    return pa.table(
        {
            "robot_id": [key["robot_id"]] * n,
            "env_id": [key["env_id"]] * n,
            "log_id": [key["log_id"]] * n,
            "map_version": [map_version] * n,
            "deblur": [deblur] * n,
            "crop_id": [f"{key['log_id']}:{c.frame_idx}:{c.box.instance_id}" for c in cuts],
            "frame_idx": [c.frame_idx for c in cuts],
            "stamp_ns": [c.stamp_ns for c in cuts],
            "instance_id": [c.box.instance_id for c in cuts],
            "x0": [c.box.x0 for c in cuts],
            "y0": [c.box.y0 for c in cuts],
            "x1": [c.box.x1 for c in cuts],
            "y1": [c.box.y1 for c in cuts],
            "visible_px": [c.box.visible_px for c in cuts],
            "blur_score": pa.array([c.blur for c in cuts], pa.float32()),
            "jpeg": [c.jpeg for c in cuts],
            "fingerprint": [fingerprint] * n,
        }
    )


def _best(cuts: list[_Cut], n: int) -> list[_Cut]:
    by_instance: dict[int, list[_Cut]] = {}
    for c in cuts:
        by_instance.setdefault(c.box.instance_id, []).append(c)
    keep: list[_Cut] = []
    for group in by_instance.values():
        group.sort(key=lambda c: (-crop_score(c.box.visible_px, c.blur), c.frame_idx))
        keep.extend(group[:n])
    keep.sort(key=lambda c: (c.frame_idx, c.box.instance_id))
    return keep
