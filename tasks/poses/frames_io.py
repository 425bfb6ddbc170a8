"""Reading what the estimators need out of the frames and scans tables."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tasks.frame_codec import decode_depth_mm
from tasks.poses.config import PoseError

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]
U16 = NDArray[np.uint16]


@dataclass(frozen=True)
class Pinhole:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def scaled(self, s: float) -> Pinhole:
        w, h = round(self.width * s), round(self.height * s)
        sx, sy = w / self.width, h / self.height
        return Pinhole(w, h, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)

    def matrix(self) -> F64:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


def log_name(frames: pa.Table) -> str:
    if frames.num_rows == 0:
        return "<empty log>"
    row = frames.slice(0, 1).select(["robot_id", "env_id", "log_id"]).to_pylist()[0]
    return f"{row['robot_id']}/{row['env_id']}/{row['log_id']}"


def frame_stamps_s(frames: pa.Table) -> F64:
    stamps = np.asarray(frames.column("stamp_ns").to_numpy(), dtype=np.int64)
    return np.asarray(stamps * 1e-9, dtype=np.float64)


def camera_intrinsics(frames: pa.Table) -> Pinhole:
    """The one pinhole model of a log's frames; odometry cannot mix cameras."""
    cols = ("width", "height", "fx", "fy", "cx", "cy")
    distinct = {tuple(r[c] for c in cols) for r in frames.select(list(cols)).to_pylist()}
    if len(distinct) != 1:
        raise PoseError(f"log {log_name(frames)}: frames have {len(distinct)} different intrinsics")
    w, h, fx, fy, cx, cy = distinct.pop()
    return Pinhole(int(w), int(h), float(fx), float(fy), float(cx), float(cy))


def decode_depth(data: bytes | None, cam: Pinhole) -> U16 | None:
    """uint16 millimetres, or None when the frame has no (readable) depth."""
    if data is None:
        return None
    try:
        return decode_depth_mm(data, (cam.height, cam.width))
    except ValueError:
        return None


def resize_rgbd(rgb: U8, depth: U16, size: tuple[int, int]) -> tuple[U8, U16]:
    """Resize to (width, height): area-averaged colour, nearest depth (no mixed-surface depths)."""
    if rgb.shape[1] == size[0] and rgb.shape[0] == size[1]:
        return rgb, depth
    rgb_s = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    depth_s = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST)
    return np.asarray(rgb_s, dtype=np.uint8), np.asarray(depth_s, dtype=np.uint16)


def back_project(depth_mm: U16, cam: Pinhole, stride: int) -> F64:
    """Nx3 points in the camera frame (metres) from every ``stride``-th valid depth pixel."""
    d = depth_mm[::stride, ::stride]
    v, u = np.nonzero(d)
    z = d[v, u].astype(np.float64) * 1e-3
    u_px = u.astype(np.float64) * stride
    v_px = v.astype(np.float64) * stride
    return np.stack([(u_px - cam.cx) * z / cam.fx, (v_px - cam.cy) * z / cam.fy, z], axis=1)


def scan_points(data: bytes) -> F64:
    pts = np.frombuffer(data, dtype="<f4")
    if pts.size % 3:
        raise ValueError(f"scan payload of {len(data)} bytes is not xyz float32 triples")
    return pts.reshape(-1, 3).astype(np.float64)
