"""Instance mask -> boxes -> square crops (the GOAT size rule) -> JPEG bytes."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class CropBox:
    instance_id: int
    x0: int
    y0: int
    x1: int  # exclusive
    y1: int  # exclusive
    visible_px: int


def boxes_from_mask(
    mask: NDArray[np.integer], min_side: int = 15, min_area: int = 1000
) -> list[CropBox]:
    """One box per instance id in the mask (0 = none), ascending by id; boxes with a side under
    min_side or an area under min_area pixels are dropped."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return []
    ids = mask[ys, xs]
    order = np.argsort(ids, kind="stable")
    ids, ys, xs = ids[order], ys[order], xs[order]
    uniq, start, count = np.unique(ids, return_index=True, return_counts=True)
    x0, x1 = np.minimum.reduceat(xs, start), np.maximum.reduceat(xs, start) + 1
    y0, y1 = np.minimum.reduceat(ys, start), np.maximum.reduceat(ys, start) + 1
    boxes = []
    for k, inst in enumerate(uniq):
        w, h = int(x1[k] - x0[k]), int(y1[k] - y0[k])
        if w < min_side or h < min_side or w * h < min_area:
            continue
        boxes.append(
            CropBox(int(inst), int(x0[k]), int(y0[k]), int(x1[k]), int(y1[k]), int(count[k]))
        )
    return boxes


def boxes_from_block_mask(
    small: NDArray[np.integer], block: int, width: int, height: int,
    min_side: int = 15, min_area: int = 1000,
) -> list[CropBox]:
    """Boxes of a full-size mask that repeats each value of ``small`` over a block x block
    square (a ray-cast at reduced resolution), computed on the small grid."""
    boxes = []
    for b in boxes_from_mask(small, 1, 1):
        x0, y0 = b.x0 * block, b.y0 * block
        x1, y1 = min(b.x1 * block, width), min(b.y1 * block, height)
        w, h = x1 - x0, y1 - y0
        if w < min_side or h < min_side or w * h < min_area:
            continue
        boxes.append(CropBox(b.instance_id, x0, y0, x1, y1, b.visible_px * block * block))
    return boxes


def square_bounds(box: CropBox) -> tuple[int, int, int]:
    """(x0, y0, side) of the square on the box's longer side, centred on the box."""
    w, h = box.x1 - box.x0, box.y1 - box.y0
    side = max(w, h)
    return box.x0 - (side - w) // 2, box.y0 - (side - h) // 2, side


def square_crop(rgb: NDArray[np.uint8], box: CropBox) -> U8:
    """The square crop; the part of it outside the image is black."""
    sx, sy, side = square_bounds(box)
    out = np.zeros((side, side, *rgb.shape[2:]), dtype=rgb.dtype)
    height, width = rgb.shape[:2]
    ax0, ay0 = max(sx, 0), max(sy, 0)
    ax1, ay1 = min(sx + side, width), min(sy + side, height)
    if ax1 > ax0 and ay1 > ay0:
        out[ay0 - sy : ay1 - sy, ax0 - sx : ax1 - sx] = rgb[ay0:ay1, ax0:ax1]
    return out


def encode_jpeg(rgb: NDArray[np.uint8], quality: int = 90) -> bytes:
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ValueError("JPEG encoding failed")
    return bytes(buf.tobytes())
