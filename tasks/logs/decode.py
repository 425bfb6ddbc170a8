"""Decode ROS image, depth, camera-info and point-cloud messages into numpy arrays and PNG/JPEG."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]
U16 = NDArray[np.uint16]
F32 = NDArray[np.float32]

RGB_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
# Level 1 with the UP filter and RLE strategy: on 7-Scenes frames 2.5x faster than plain
# level 1 (10 ms colour, 5 ms depth on this machine), at about the same size.
PNG_PARAMS = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
]
JPEG_MAGIC = b"\xff\xd8\xff"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_BGR_FROM = {
    "rgb8": cv2.COLOR_RGB2BGR, "rgba8": cv2.COLOR_RGBA2BGR,
    "bgra8": cv2.COLOR_BGRA2BGR, "mono8": cv2.COLOR_GRAY2BGR,
}


class DecodeError(ValueError):
    """One message's payload cannot be decoded (garbled bytes, wrong sizes)."""


@dataclass(frozen=True)
class EncodedRgb:
    width: int
    height: int
    fmt: str  # 'jpeg' | 'png'
    data: bytes
    blur_score: float


def encode_png(arr: NDArray[Any]) -> bytes:
    ok, buf = cv2.imencode(".png", arr, PNG_PARAMS)
    if not ok:
        raise DecodeError(f"PNG encoding failed for array {arr.dtype} {arr.shape}")
    return buf.tobytes()


def blur_score(gray: U8) -> float:
    """Variance of the Laplacian: low for blurred frames."""
    _, std = cv2.meanStdDev(cv2.Laplacian(gray, cv2.CV_32F))
    return float(std[0, 0]) ** 2


def _rows(msg: Any, channels: int, dtype: str) -> NDArray[Any]:
    """The pixel array of a raw sensor_msgs/Image, honouring step padding and endianness."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if h == 0 or w == 0 or step < w * channels * itemsize or data.size < h * step:
        raise DecodeError(
            f"image {msg.encoding} {w}x{h} step {step}: {data.size} data bytes, need {h * step}"
        )
    rows = data[: h * step].reshape(h, step)[:, : w * channels * itemsize]
    order = ">" if msg.is_bigendian else "<"
    arr = np.ascontiguousarray(rows).view(np.dtype(order + dtype))
    return arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)


def bgr_from_image(msg: Any) -> U8:
    enc = str(msg.encoding)
    if enc not in RGB_ENCODINGS:
        raise DecodeError(f"unsupported colour encoding {enc!r}; expected one of {RGB_ENCODINGS}")
    channels = {"mono8": 1, "rgba8": 4, "bgra8": 4}.get(enc, 3)
    arr = _rows(msg, channels, "u1")
    if enc == "bgr8":
        return np.ascontiguousarray(arr)
    return np.asarray(cv2.cvtColor(arr, _BGR_FROM[enc]), dtype=np.uint8)


def encode_bgr(bgr: U8) -> EncodedRgb:
    gray = np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    h, w = bgr.shape[:2]
    return EncodedRgb(w, h, "png", encode_png(bgr), blur_score(gray))


def encode_rgb_image(msg: Any) -> EncodedRgb:
    return encode_bgr(bgr_from_image(msg))


def encode_rgb_bytes(data: bytes) -> EncodedRgb:
    """JPEG bytes pass through unchanged (decoded once, in grey, to check them and score blur);
    any other format (PNG, ...) is decoded and re-encoded as a lossless PNG."""
    if not data:
        raise DecodeError("empty compressed image (0 bytes)")  # cv2.imdecode asserts on it
    buf = np.frombuffer(data, dtype=np.uint8)
    if data[:3] == JPEG_MAGIC:
        gray = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise DecodeError(f"corrupt JPEG ({len(data)} bytes)")
        h, w = gray.shape
        return EncodedRgb(w, h, "jpeg", data, blur_score(np.asarray(gray, dtype=np.uint8)))
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if bgr is None:
        raise DecodeError(f"undecodable compressed image ({len(data)} bytes, magic {data[:4]!r})")
    return encode_bgr(np.asarray(bgr, dtype=np.uint8))


def depth_mm_from_metres(metres: NDArray[Any]) -> U16:
    mm = np.nan_to_num(np.asarray(metres, dtype=np.float64) * 1000.0, nan=0.0, posinf=0.0,
                       neginf=0.0)
    return np.clip(np.rint(mm), 0, 65535).astype(np.uint16)


def depth_mm_from_image(msg: Any) -> U16:
    enc = str(msg.encoding)
    if enc in ("16UC1", "mono16"):
        return np.asarray(_rows(msg, 1, "u2"), dtype=np.uint16)
    if enc == "32FC1":
        return depth_mm_from_metres(_rows(msg, 1, "f4"))
    raise DecodeError(f"unsupported depth encoding {enc!r}; expected one of {DEPTH_ENCODINGS}")


def depth_mm_from_compressed(fmt: str, data: bytes) -> U16:
    """compressed_depth_image_transport: a 12-byte header (int32 format, float32 quantisation
    A and B), then a PNG: uint16 millimetres for 16UC1, quantised inverse depth for 32FC1."""
    if len(data) < 12 + len(PNG_MAGIC):
        raise DecodeError(f"compressedDepth payload of {len(data)} bytes is too short")
    _, quant_a, quant_b = struct.unpack("<iff", data[:12])
    png = np.frombuffer(data, dtype=np.uint8, offset=12)
    raw = cv2.imdecode(png, cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise DecodeError(f"compressedDepth ({fmt!r}): not a 16-bit single-channel PNG")
    if fmt.split(";")[0].strip() == "32FC1":
        with np.errstate(divide="ignore"):
            metres = np.where(raw > 0, quant_a / (raw.astype(np.float64) - quant_b), 0.0)
        return depth_mm_from_metres(metres)
    return np.asarray(raw, dtype=np.uint16)


def is_compressed_depth(fmt: str) -> bool:
    return "compresseddepth" in fmt.lower()


def intrinsics_from_camera_info(msg: Any) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy); ROS2 names the matrix ``k``, ROS1 ``K``."""
    k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64)
    if k.size != 9 or k[0] <= 0 or k[4] <= 0:
        raise DecodeError(f"camera info K {k.tolist()} has no focal length")
    return float(k[0]), float(k[4]), float(k[2]), float(k[5])


_POINT_TYPES = {7: "f4", 8: "f8"}  # sensor_msgs/PointField FLOAT32, FLOAT64


def pointcloud_xyz(msg: Any) -> F32:
    """Nx3 float32 finite points of a PointCloud2, whatever its point_step and field layout."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise DecodeError(f"point cloud has no field(s) {missing}; fields: {sorted(fields)}")
    order = ">" if msg.is_bigendian else "<"
    formats = []
    for name in "xyz":
        kind = _POINT_TYPES.get(int(fields[name].datatype))
        if kind is None:
            raise DecodeError(f"point field {name} has datatype {fields[name].datatype}, "
                              "expected FLOAT32 (7) or FLOAT64 (8)")
        formats.append(order + kind)
    step, width, height = int(msg.point_step), int(msg.width), int(msg.height)
    row_step = int(msg.row_step) or step * width
    dtype = np.dtype({"names": list("xyz"), "formats": formats,
                      "offsets": [int(fields[n].offset) for n in "xyz"], "itemsize": step})
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < height * row_step or row_step < step * width:
        raise DecodeError(f"point cloud {width}x{height}, row_step {row_step}: "
                          f"only {data.size} data bytes")
    rows = data[: height * row_step].reshape(height, row_step)[:, : step * width]
    pts = np.ascontiguousarray(rows).reshape(-1).view(dtype)
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], axis=1).astype(np.float32)
    return np.ascontiguousarray(xyz[np.isfinite(xyz).all(axis=1)])
