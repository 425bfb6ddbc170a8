"""Decoding the frames table's encoded images, in parallel threads (OpenCV releases the GIL)."""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, overload

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from tasks.ordered_map import ordered_map
from tasks.transforms import pose7_to_matrix

U8 = NDArray[np.uint8]
F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
Intrinsics = tuple[float, float, float, float]
_ZSTD = pa.Codec("zstd", compression_level=1)
_DEPTH_HEADER = struct.Struct("<II")
_REDUCED = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}


def decode_rgb(data: bytes, reduce: int = 1) -> U8:
    """RGB uint8 HxWx3 from JPEG/PNG bytes (OpenCV decodes to BGR); ``reduce`` 2, 4 or 8 gives
    1/reduce of the size (rounded up), which a JPEG decoder produces for a fraction of the cost
    of a full decode."""
    if reduce not in _REDUCED:
        raise ValueError(f"reduce must be one of {sorted(_REDUCED)}, got {reduce}")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), _REDUCED[reduce])
    if bgr is None:
        raise ValueError("undecodable colour image")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


class DecodedImages(Sequence[U8]):
    """Encoded images decoded when read: a home's 740 phone photos at 1280 x 960 take 2.7 GB
    decoded, so the stages that embed them take one batch at a time (``images[i:j]``)."""

    def __init__(self, blobs: Sequence[bytes]) -> None:
        self._blobs = blobs

    def __len__(self) -> int:
        return len(self._blobs)

    @overload
    def __getitem__(self, index: int) -> U8: ...

    @overload
    def __getitem__(self, index: slice) -> list[U8]: ...

    def __getitem__(self, index: int | slice) -> U8 | list[U8]:
        if isinstance(index, slice):
            return [decode_rgb(b) for b in self._blobs[index]]
        return decode_rgb(self._blobs[index])


def encode_rgb_png(rgb: U8) -> bytes:
    ok, buf = cv2.imencode(
        ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def encode_depth_mm(mm: NDArray[np.uint16]) -> bytes:
    """The frames table's depth encoding: height and width (two little-endian uint32), then the
    uint16 millimetres, rows little-endian, as one zstd frame (level 1). Every later stage reads
    each frame's depth; on 7-Scenes this decodes 3.8x faster than 16-bit PNG (0.91 vs 3.45 ms a
    640x480 frame here) at the size of the dataset's own PNGs (97 vs 88 kB)."""
    if mm.ndim != 2 or mm.dtype != np.uint16:
        raise ValueError(f"depth must be a 2-D uint16 array, got {mm.dtype} {mm.shape}")
    raw = np.ascontiguousarray(mm, dtype="<u2").tobytes()
    return _DEPTH_HEADER.pack(*mm.shape) + bytes(_ZSTD.compress(raw, asbytes=True))


def decode_depth_mm(data: bytes, shape: tuple[int, int]) -> NDArray[np.uint16]:
    """uint16 millimetres of an encode_depth_mm payload; ``shape`` is the frame's (height,
    width), which the payload must have."""
    if len(data) < _DEPTH_HEADER.size:
        raise ValueError(f"undecodable depth payload ({len(data)} bytes)")
    stored = _DEPTH_HEADER.unpack_from(data)
    if stored != (int(shape[0]), int(shape[1])):
        h, w = shape
        raise ValueError(f"depth payload is {stored[0]}x{stored[1]}, the frame {h}x{w}")
    try:
        raw = _ZSTD.decompress(
            data[_DEPTH_HEADER.size :], decompressed_size=stored[0] * stored[1] * 2, asbytes=True
        )
    except (OSError, ValueError, pa.ArrowException) as exc:
        raise ValueError(f"undecodable depth payload ({len(data)} bytes): {exc}") from exc
    return np.frombuffer(raw, dtype="<u2").reshape(stored).astype(np.uint16, copy=False)


def decode_depth_m(data: bytes | None, shape: tuple[int, int]) -> F32:
    """Depth in metres (0 = no reading) of a frames-table depth payload; zeros when absent."""
    out = np.zeros(shape, np.float32)
    if data is not None:
        np.multiply(decode_depth_mm(data, shape), np.float32(1e-3), out=out)
    return out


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


def in_frame_order(table: pa.Table) -> pa.Table:
    """``table`` sorted by frame_idx; itself when it already is, as tables read back are: sorting
    copies every image in it."""
    idx = table.column("frame_idx")
    if table.num_rows < 2 or pc.all(pc.greater_equal(idx[1:], idx[:-1])).as_py():
        return table
    return table.sort_by("frame_idx")


def rows_in_batches(table: pa.Table, batch_rows: int = 32) -> Iterator[dict[str, Any]]:
    """Rows as dicts, converted to Python a batch at a time: the images of a long log are not
    all copied out of Arrow at once."""
    for batch in table.to_batches(max_chunksize=batch_rows):
        yield from batch.to_pylist()


def iter_frames(
    frames: pa.Table,
    poses: pa.Table | None = None,
    rgb_override: dict[int, bytes] | None = None,
    labels: dict[int, bytes] | None = None,
    need_rgb: bool = True,
    rgb_reduce: int = 1,
    threads: int = 2,
    prefetch: int = 8,
) -> Iterator[Frame]:
    """Frames in frame order, decoded by a small thread pool a few frames ahead of the consumer.

    ``rgb_override`` replaces a frame's colour image (deblurred frames); ``labels`` attaches
    segment label images; with ``rgb_reduce`` > 1 the colour image is decoded at 1/rgb_reduce of
    its size (see decode_rgb), the depth stays at full size.
    """
    rows = rows_in_batches(
        in_frame_order(frames).select(
            ["frame_idx", "stamp_ns", "width", "height", "fx", "fy", "cx", "cy", "rgb", "depth_mm"]
        )
    )
    pose_of = poses_by_frame(poses) if poses is not None else {}

    def load(row: dict[str, Any]) -> Frame:
        idx = int(row["frame_idx"])
        shape = (int(row["height"]), int(row["width"]))
        rgb_bytes = (rgb_override or {}).get(idx, row["rgb"])
        rgb = decode_rgb(rgb_bytes, rgb_reduce) if need_rgb else np.zeros((*shape, 3), np.uint8)
        lab = decode_labels(labels[idx]) if labels is not None and idx in labels else None
        return Frame(
            frame_idx=idx,
            stamp_ns=int(row["stamp_ns"]),
            rgb=rgb,
            depth_m=decode_depth_m(row["depth_mm"], shape),
            intrinsics=(float(row["fx"]), float(row["fy"]), float(row["cx"]), float(row["cy"])),
            camera_to_world=pose_of.get(idx),
            labels=lab,
        )

    yield from ordered_map(load, rows, threads=threads, ahead=max(prefetch - threads, 0))
