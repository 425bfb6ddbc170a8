"""A contact sheet: per target, the robot's best view (frame and crop) beside phone photos."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageOps

U8 = NDArray[np.uint8]
TILE = 240


def _fit(img: U8, size: int = TILE) -> U8:
    h, w = img.shape[:2]
    s = size / max(h, w)
    small = cv2.resize(
        img,
        (max(1, int(w * s)), max(1, int(h * s))),
        interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_NEAREST,
    )
    out = np.full((size, size, 3), 255, np.uint8)
    y, x = (size - small.shape[0]) // 2, (size - small.shape[1]) // 2
    out[y : y + small.shape[0], x : x + small.shape[1]] = small
    return out


def load_upright(path: Path) -> U8:
    """A JPEG as a viewer shows it (EXIF orientation applied)."""
    with Image.open(path) as im:
        return np.asarray(ImageOps.exif_transpose(im).convert("RGB"), dtype=np.uint8)


def robot_crop(frame: U8, mask: NDArray[np.bool_], margin: float = 0.3) -> U8:
    ys, xs = np.nonzero(mask)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    m = int(max(y1 - y0, x1 - x0) * margin) + 4
    return frame[max(0, y0 - m) : y1 + m, max(0, x0 - m) : x1 + m]


def make_contact_sheet(
    rows: list[tuple[str, U8, NDArray[np.bool_], list[Path]]], path: Path
) -> None:
    """rows: (label, robot frame, target mask in that frame, phone photo files)."""
    lines = []
    for label, frame, mask, photos in rows:
        boxed = frame.copy()
        ys, xs = np.nonzero(mask)
        cv2.rectangle(
            boxed,
            (int(xs.min()) - 3, int(ys.min()) - 3),
            (int(xs.max()) + 3, int(ys.max()) + 3),
            (255, 40, 40),
            2,
        )
        tiles = [_fit(boxed), _fit(robot_crop(frame, mask))]
        tiles += [_fit(load_upright(p)) for p in photos]
        line = np.concatenate(tiles, 1)
        cv2.putText(line, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(
            line, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA
        )
        lines.append(line)
    width = max(line.shape[1] for line in lines)
    sheet = np.concatenate(
        [
            np.pad(line, ((0, 4), (0, width - line.shape[1]), (0, 0)), constant_values=255)
            for line in lines
        ],
        0,
    )
    Image.fromarray(sheet).save(path, format="JPEG", quality=90)
