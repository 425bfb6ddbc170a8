"""DIR/robot/<instance>/*, DIR/photos/{train,query}/<instance>/* -> crops, photos, links."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
from PIL import Image

from schemas import validate
from tasks.photos.folder import photos_table, scan_photo_folder
from tasks.photos.links import link_by_ground_truth, links_table
from tasks.photos.loading import PhotoError, load_photo

IMPORT_ROBOT_ID = "import"
NO_DEBLUR = "none"  # imported crops are used as they come
_JPEG_MAGIC = b"\xff\xd8\xff"


class CropDatasetError(ValueError):
    """The dataset folder does not have the import layout."""


@dataclass(frozen=True)
class ImportedCrops:
    crops: pa.Table
    photos: pa.Table
    links: pa.Table
    instance_names: dict[int, str]


def _blur_score(rgb: np.ndarray) -> float:
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(gray, cv2.CV_64F).var())


def _jpeg_bytes(original: bytes, rgb: np.ndarray) -> bytes:
    if original.startswith(_JPEG_MAGIC):
        return original
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=95)
    return buf.getvalue()


def _instance_dirs(root: Path) -> list[Path]:
    robot = root / "robot"
    if not robot.is_dir():
        raise CropDatasetError(f"{root}: no robot/ folder")
    dirs = sorted(p for p in robot.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not dirs:
        raise CropDatasetError(f"{robot}: no instance folders")
    return dirs


def import_crop_dataset(root: Path, env_id: str, fingerprint: str) -> ImportedCrops:
    dirs = _instance_dirs(root)
    names = {i: d.name for i, d in enumerate(dirs)}
    ids = {name: i for i, name in names.items()}
    log_id = root.resolve().name
    map_version = f"import-{fingerprint[:12]}"

    entries = scan_photo_folder(root / "photos")
    for entry in entries:
        if entry.object_name not in ids:
            raise CropDatasetError(
                f"{entry.path.parent}: photo folder names no instance of {root / 'robot'}"
            )

    cols: dict[str, list[object]] = {k: [] for k in (
        "crop_id", "frame_idx", "instance_id", "x1", "y1", "visible_px", "blur_score", "jpeg",
    )}
    frame_idx = 0
    for instance_id, d in enumerate(dirs):
        for path in sorted(p for p in d.iterdir() if p.is_file() and not p.name.startswith(".")):
            try:
                img = load_photo(path, root=root)
            except PhotoError as exc:
                raise CropDatasetError(str(exc)) from exc
            h, w = img.rgb.shape[:2]
            for key, value in (
                ("crop_id", f"{log_id}/{d.name}/{path.name}"), ("frame_idx", frame_idx),
                ("instance_id", instance_id), ("x1", w), ("y1", h), ("visible_px", w * h),
                ("blur_score", _blur_score(img.rgb)), ("jpeg", _jpeg_bytes(img.original, img.rgb)),
            ):
                cols[key].append(value)
            frame_idx += 1
    n = frame_idx
    crops = pa.table(
        {
            "robot_id": [IMPORT_ROBOT_ID] * n, "env_id": [env_id] * n, "log_id": [log_id] * n,
            "map_version": [map_version] * n,
            "deblur": [NO_DEBLUR] * n,
            "crop_id": cols["crop_id"],
            "frame_idx": pa.array(cols["frame_idx"], pa.int32()),
            "stamp_ns": pa.array(cols["frame_idx"], pa.int64()),
            "instance_id": pa.array(cols["instance_id"], pa.int32()),
            "x0": pa.array([0] * n, pa.int32()), "y0": pa.array([0] * n, pa.int32()),
            "x1": pa.array(cols["x1"], pa.int32()), "y1": pa.array(cols["y1"], pa.int32()),
            "visible_px": pa.array(cols["visible_px"], pa.int32()),
            "blur_score": pa.array(cols["blur_score"], pa.float32()),
            "jpeg": pa.array(cols["jpeg"], pa.binary()),
            "fingerprint": [fingerprint] * n,
        }
    )
    photos = photos_table(entries, env_id, fingerprint, added_ns=0).table
    photographed = sorted({e.object_name for e in entries})
    links = link_by_ground_truth({name: ids[name] for name in photographed})
    return ImportedCrops(
        crops=validate("crops", crops),
        photos=photos,
        links=links_table(links, env_id, map_version, fingerprint),
        instance_names=names,
    )
