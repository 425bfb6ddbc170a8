"""Turn a 7-Scenes folder into a ROS log with real message types (tests, ingest benchmark)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from tasks.logs.folders import list_sevenscenes
from tasks.logs.writer import LogWriter
from tasks.transforms import pose7_to_matrix

RGB_TOPIC = "/camera/rgb/image_raw"
DEPTH_TOPIC = "/camera/depth/image_raw"
CAMERA_INFO_TOPIC = "/camera/rgb/camera_info"
WORLD_FRAME = "world"
CAMERA_FRAME = "camera_rgb_optical_frame"
DEFAULT_START_NS = 1_600_000_000_000_000_000


def sevenscenes_to_log(
    src: Path,
    out: Path,
    fmt: Literal["ros1", "ros2", "mcap"],
    with_tf: bool,
    n_frames: int | None = None,
    compressed: bool = False,
    start_ns: int = DEFAULT_START_NS,
) -> Path:
    """RGB (rgb8, or the original JPEG bytes when ``compressed``), 16UC1 depth (or
    compressedDepth), CameraInfo, and with ``with_tf`` a /tf world->camera per frame; 30 Hz.

    Depth is published in the colour optical frame (registered), as 7-Scenes treats it.
    """
    listing = list_sevenscenes(src)
    poses = dict(listing.poses)
    fx, fy, cx, cy = listing.intrinsics
    with LogWriter(out, fmt) as log:
        for (stamp, color), (_, depth_file) in list(zip(listing.rgb, listing.depth,
                                                        strict=True))[:n_frames]:
            t = start_ns + stamp
            jpeg = color.read_bytes()
            depth_png = depth_file.read_bytes()
            bgr = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                raise ValueError(f"cannot decode {color}")
            h, w = bgr.shape[:2]
            if with_tf and stamp in poses:
                log.tf(t, [(WORLD_FRAME, CAMERA_FRAME, pose7_to_matrix(poses[stamp]))])
            log.camera_info(CAMERA_INFO_TOPIC, t, CAMERA_FRAME, w, h, fx, fy, cx, cy)
            if compressed:
                log.compressed_image(RGB_TOPIC + "/compressed", t, CAMERA_FRAME, jpeg)
                log.compressed_depth(DEPTH_TOPIC + "/compressedDepth", t, CAMERA_FRAME,
                                     depth_png)
            else:
                log.image(RGB_TOPIC, t, CAMERA_FRAME, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                depth = cv2.imdecode(np.frombuffer(depth_png, dtype=np.uint8),
                                     cv2.IMREAD_UNCHANGED)
                if depth is None:
                    raise ValueError(f"cannot decode {depth_file}")
                log.depth(DEPTH_TOPIC, t, CAMERA_FRAME, depth)
    return out
