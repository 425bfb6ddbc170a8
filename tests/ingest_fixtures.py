"""Shared helpers of the ingest tests: where the real data is, small logs built into tmp dirs."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import Writer as Ros1Writer

from tasks.logs.folders import list_sevenscenes
from tasks.transforms import pose7_to_matrix

DATA = Path(
    os.environ.get("BRIDGENAV_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
SEVENSCENES = DATA / "sevenscenes-redkitchen"
BAGS = DATA / "bags"
RGBD_FORMATS = DATA / "rgbd-formats"
N_FRAMES = 24


def require(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real data not found: {path}")
    return path


def sevenscenes_frame(
    n: int,
) -> tuple[bytes, NDArray[np.uint8], NDArray[np.uint16], NDArray[np.float64]]:
    """JPEG bytes, decoded BGR pixels, depth (uint16 mm) and camera-to-world pose of frame n."""
    stem = SEVENSCENES / f"frame-{n:06d}"
    jpeg = Path(f"{stem}.color.jpg").read_bytes()
    bgr = np.asarray(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), np.uint8)
    depth = np.asarray(cv2.imread(f"{stem}.depth.png", cv2.IMREAD_UNCHANGED), np.uint16)
    pose = np.loadtxt(f"{stem}.pose.txt")
    return jpeg, bgr, depth, pose


def decode(data: bytes) -> NDArray[np.generic]:
    out = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert out is not None
    return np.asarray(out)


def shipped_poses(n: int) -> list[NDArray[np.float64]]:
    listing = list_sevenscenes(SEVENSCENES)
    return [pose7_to_matrix(p) for _, p in listing.poses[:n]]


def copy_ros1(src: Path, dst: Path, edit: Callable[[str, int, bytes], bytes | None]) -> Path:
    """Copy a ROS1 bag message by message; ``edit(topic, index on topic, raw)`` returns the bytes
    to write (garbled, say) or None to drop the message."""
    counts: dict[str, int] = {}
    with Ros1Reader(src) as reader, Ros1Writer(dst) as writer:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in reader.connections
        }
        for conn, stamp, raw in reader.messages():
            i = counts.get(conn.topic, 0)
            counts[conn.topic] = i + 1
            data = edit(conn.topic, i, raw)
            if data is not None:
                writer.write(conns[conn.id], stamp, data)
    return dst
