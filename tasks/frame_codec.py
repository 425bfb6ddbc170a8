"""Decoding the frames table's encoded images, in parallel threads (OpenCV releases the GIL)."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tasks.transforms import pose7_to_matrix

U8 = NDArray[np.uint8]
F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
Intrinsics = tuple[float, float, float, float]


def decode_rgb(data: bytes) -> U8:
    """RGB uint8 HxWx3 from JPEG/PNG bytes (OpenCV decodes to BGR)."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("undecodable colour image")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def encode_rgb_png(rgb: U8) -> bytes:
    ok, buf = cv2.imencode(
        ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def decode_depth_m(data: bytes | None, shape: tuple[int, int]) -> F32:
    """Depth in metres (0 = no reading) from a 16-bit millimetre PNG; zeros when absent."""
    if data is None:
        return np.zeros(shape, np.float32)
    mm = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if mm is None or mm.dtype != np.uint16:
        raise ValueError("undecodable 16-bit depth image")
    return np.asarray(mm, dtype=np.float32) * np.float32(1e-3)


def decode_labels(data: bytes) -> NDArray[np.int32]:
    lab = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if lab is None:
        raise ValueError("undecodable label image")
    return np.asarray(lab, dtype=np.int32)


@dataclass(frozen=True)
class Frame:
    frame_idx: int
    stamp_ns: int
    rgb: U8
    depth_m: F32
    intrinsics: Intrinsics
    camera_to_world: F64 | None
    labels: NDArray[np.int32] | None = None


def poses_by_frame(poses: pa.Table) -> dict[int, F64]:
    cols = poses.select(["frame_idx", "x", "y", "z", "qx", "qy", "qz", "qw"]).to_pydict()
    out: dict[int, F64] = {}
    for i, idx in enumerate(cols["frame_idx"]):
        out[int(idx)] = pose7_to_matrix(
            [cols[k][i] for k in ("x", "y", "z", "qx", "qy", "qz", "qw")]
        )
    return out


def iter_frames(
    frames: pa.Table,
    poses: pa.Table | None = None,
    rgb_override: dict[int, bytes] | None = None,
    labels: dict[int, bytes] | None = None,
    need_rgb: bool = True,
    threads: int = 2,
    prefetch: int = 8,
) -> Iterator[Frame]:
    """Frames in frame order, decoded by a small thread pool a few frames ahead of the consumer.

    ``rgb_override`` replaces a frame's colour image (deblurred frames); ``labels`` attaches
    segment label images.
    """
    frames = frames.sort_by("frame_idx")
    cols = frames.select(
        ["frame_idx", "stamp_ns", "width", "height", "fx", "fy", "cx", "cy", "rgb", "depth_png"]
    ).to_pydict()
    pose_of = poses_by_frame(poses) if poses is not None else {}
    n = len(cols["frame_idx"])

    def load(i: int) -> Frame:
        idx = int(cols["frame_idx"][i])
        shape = (int(cols["height"][i]), int(cols["width"][i]))
        rgb_bytes = (rgb_override or {}).get(idx, cols["rgb"][i])
        rgb = decode_rgb(rgb_bytes) if need_rgb else np.zeros((*shape, 3), np.uint8)
        lab = decode_labels(labels[idx]) if labels is not None and idx in labels else None
        return Frame(
            frame_idx=idx,
            stamp_ns=int(cols["stamp_ns"][i]),
            rgb=rgb,
            depth_m=decode_depth_m(cols["depth_png"][i], shape),
            intrinsics=(
                float(cols["fx"][i]),
                float(cols["fy"][i]),
                float(cols["cx"][i]),
                float(cols["cy"][i]),
            ),
            camera_to_world=pose_of.get(idx),
            labels=lab,
        )

    with ThreadPoolExecutor(max_workers=threads) as pool:
        window = [pool.submit(load, i) for i in range(min(prefetch, n))]
        for i in range(n):
            frame = window.pop(0).result()
            nxt = i + len(window) + 1
            if nxt < n:
                window.append(pool.submit(load, nxt))
            yield frame
