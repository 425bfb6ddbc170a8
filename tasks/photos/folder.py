"""A photo folder (root/train/<object>/*, root/query/<object>/*) and its photos table."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
from PIL import Image

from schemas import validate
from tasks.photos.loading import PhotoError, check_inside, load_photo

SPLITS = ("train", "query")
JPEG_QUALITY = 95


@dataclass(frozen=True)
class PhotoEntry:
    path: Path
    object_name: str
    split: str
    root: Path


@dataclass(frozen=True)
class PhotosTable:
    table: pa.Table
    duplicates: list[Path]  # files skipped because an identical file came earlier


def scan_photo_folder(root: Path) -> list[PhotoEntry]:
    """Every photo file in sorted order; hidden files are ignored, escaping links refused."""
    if not root.is_dir():
        raise PhotoError(f"{root}: photo folder does not exist")
    entries = []
    for split in SPLITS:
        split_dir = root / split
        if not split_dir.is_dir():
            continue
        for obj_dir in sorted(p for p in split_dir.iterdir() if p.is_dir()):
            check_inside(obj_dir, root)
            for path in sorted(obj_dir.iterdir()):
                if path.name.startswith(".") or path.is_dir():
                    continue
                check_inside(path, root)
                entries.append(PhotoEntry(path, obj_dir.name, split, root))
    return entries


def _jpeg(rgb: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=JPEG_QUALITY)
    return buf.getvalue()


def photos_table(
    entries: list[PhotoEntry], env_id: str, fingerprint: str, added_ns: int
) -> PhotosTable:
    rows: dict[str, list[object]] = {name: [] for name in (
        "photo_id", "object_name", "split", "source_path", "width", "height",
        "exif_orientation", "image_jpeg", "original",
    )}
    seen: set[str] = set()
    duplicates = []
    for entry in entries:
        photo = load_photo(entry.path, root=entry.root)
        if photo.sha256 in seen:
            duplicates.append(entry.path)
            continue
        seen.add(photo.sha256)
        h, w = photo.rgb.shape[:2]
        for key, value in (
            ("photo_id", photo.sha256), ("object_name", entry.object_name),
            ("split", entry.split),
            ("source_path", entry.path.relative_to(entry.root).as_posix()),
            ("width", w), ("height", h), ("exif_orientation", photo.exif_orientation),
            ("image_jpeg", _jpeg(photo.rgb)), ("original", photo.original),
        ):
            rows[key].append(value)
    n = len(rows["photo_id"])
    table = pa.table(
        {
            "robot_id": pa.nulls(n, pa.string()),
            "env_id": [env_id] * n,
            **{k: pa.array(v, pa.binary()) if k in {"image_jpeg", "original"} else v
               for k, v in rows.items()},
            "exif_orientation": pa.array(rows["exif_orientation"], pa.int32()),
            "added_ns": pa.array([added_ns] * n, pa.int64()),
            "fingerprint": [fingerprint] * n,
        }
    )
    return PhotosTable(validate("photos", table), duplicates)
