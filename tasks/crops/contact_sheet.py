"""A contact sheet of a log's crops: one row per map instance, its best crops side by side, so a
person can see at a glance whether each instance is one object (and which objects share one)."""

from __future__ import annotations

from collections import defaultdict

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tasks.crops.select import crop_score
from tasks.warehouse.location import WarehouseFile, WarehouseRoot, warehouse_file
from tasks.warehouse.store import safe_key

U8 = NDArray[np.uint8]
LABEL_PX = 120  # width of the text column in front of each row


def contact_sheet_file(warehouse: WarehouseRoot, env_id: str, log_id: str) -> WarehouseFile:
    """``<warehouse>/reports/<env_id>/crops-<log_id>.jpg``: the sheet of the log's newest crops."""
    return warehouse_file(warehouse, f"reports/{safe_key(env_id)}/crops-{safe_key(log_id)}.jpg")


def contact_sheet(
    crops: pa.Table,
    per_instance: int = 8,
    thumb_px: int = 96,
    max_instances: int = 300,
    title: str = "",
) -> bytes:
    """JPEG of up to ``max_instances`` instances (most crops first), each with its
    ``per_instance`` best crops (visible area x sharpness, as crop selection ranks them)."""
    cols = crops.select(["instance_id", "visible_px", "blur_score", "jpeg"]).to_pydict()
    by_instance: dict[int, list[int]] = defaultdict(list)
    for k, inst in enumerate(cols["instance_id"]):
        by_instance[int(inst)].append(k)
    order = sorted(by_instance, key=lambda i: (-len(by_instance[i]), i))[:max_instances]
    width = LABEL_PX + per_instance * thumb_px
    rows = [_title_row(title or f"{crops.num_rows} crops, {len(by_instance)} instances", width)]
    for inst in order:
        scores = {k: crop_score(int(cols["visible_px"][k]), float(cols["blur_score"][k]))
                  for k in by_instance[inst]}
        members = sorted(scores, key=lambda k: (-scores[k], k))[:per_instance]
        row = np.full((thumb_px, width, 3), 255, np.uint8)
        _text(row, f"instance {inst}", 6, thumb_px // 2 - 6)
        _text(row, f"{len(by_instance[inst])} crops", 6, thumb_px // 2 + 14)
        for j, k in enumerate(members):
            x = LABEL_PX + j * thumb_px
            row[:, x : x + thumb_px] = _thumbnail(cols["jpeg"][k], thumb_px)
        rows.append(row)
    ok, buf = cv2.imencode(".jpg", np.vstack(rows), [cv2.IMWRITE_JPEG_QUALITY, 85])
    if not ok:
        raise ValueError("contact sheet JPEG encoding failed")
    return buf.tobytes()


def _thumbnail(jpeg: bytes, side: int) -> U8:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:  # a crop that does not decode shows as grey rather than sinking the sheet
        return np.full((side, side, 3), 128, np.uint8)
    thumb = cv2.resize(img, (side - 2, side - 2), interpolation=cv2.INTER_AREA)
    framed = cv2.copyMakeBorder(thumb, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    return np.asarray(framed, dtype=np.uint8)


def _title_row(text: str, width: int) -> U8:
    row = np.full((30, width, 3), 255, np.uint8)
    _text(row, text, 6, 21)
    return row


def _text(img: U8, text: str, x: int, y: int) -> None:
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
