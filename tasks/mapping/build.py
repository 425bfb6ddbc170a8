"""Fuse the segments of an environment's logs into one instance map."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import pyarrow as pa
from tqdm import tqdm

from tasks.frame_codec import Frame, iter_frames
from tasks.mapping.config import MapConfig
from tasks.mapping.instance_map import InstanceMap
from tasks.mapping.observation import FrameObservation, observe_frame
from tasks.ordered_map import ordered_map

#: Frames observed ahead of the one being fused (each holds its points, about 1 MB).
OBSERVE_AHEAD = 4


@dataclass(frozen=True)
class LogForMap:
    log_id: str
    frames: pa.Table
    poses: pa.Table
    segments: pa.Table


def build_map(logs: list[LogForMap], config: MapConfig, progress: bool = False) -> InstanceMap:
    """Integrate every posed frame of every log (in log, then frame order), then finalize.

    Fusing a frame depends on every frame before it, observing it (back-projection, voxel keys,
    outline samples) on nothing, so worker threads observe the next frames meanwhile: the same
    map as integrating frame by frame."""
    m = InstanceMap(config)
    total = sum(log.frames.num_rows for log in logs)
    bar = tqdm(total=total, disable=not progress, desc="map", unit="frame")
    for log in sorted(logs, key=lambda item: item.log_id):
        cols = log.segments.select(["frame_idx", "labels_png"]).to_pydict()
        labels = dict(zip(cols["frame_idx"], cols["labels_png"], strict=True))
        stream = iter_frames(log.frames, log.poses, labels=labels, need_rgb=False)
        for observation in ordered_map(partial(_observe, config), stream, ahead=OBSERVE_AHEAD):
            bar.update()
            if observation is not None:
                m.fuse(observation)
    bar.close()
    m.finalize()
    return m


def _observe(config: MapConfig, frame: Frame) -> FrameObservation | None:
    if frame.labels is None or frame.camera_to_world is None:
        return None
    return observe_frame(
        config, frame.labels, frame.depth_m, frame.intrinsics, frame.camera_to_world
    )
