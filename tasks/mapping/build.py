"""Fuse the segments of an environment's logs into one instance map."""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa
from tqdm import tqdm

from tasks.frame_codec import iter_frames
from tasks.mapping.config import MapConfig
from tasks.mapping.instance_map import InstanceMap


@dataclass(frozen=True)
class LogForMap:
    log_id: str
    frames: pa.Table
    poses: pa.Table
    segments: pa.Table


def build_map(logs: list[LogForMap], config: MapConfig, progress: bool = False) -> InstanceMap:
    """Integrate every posed frame of every log (in log, then frame order), then finalize."""
    m = InstanceMap(config)
    total = sum(log.frames.num_rows for log in logs)
    bar = tqdm(total=total, disable=not progress, desc="map", unit="frame")
    for log in sorted(logs, key=lambda item: item.log_id):
        cols = log.segments.select(["frame_idx", "labels_png"]).to_pydict()
        labels = dict(zip(cols["frame_idx"], cols["labels_png"], strict=True))
        for frame in iter_frames(log.frames, log.poses, labels=labels, need_rgb=False):
            bar.update()
            if frame.labels is None or frame.camera_to_world is None:
                continue
            m.integrate(frame.labels, frame.depth_m, frame.intrinsics, frame.camera_to_world)
    bar.close()
    m.finalize()
    return m
