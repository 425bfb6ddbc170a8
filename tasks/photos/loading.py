"""Load one user photo: upright, RGB, bounded in size, hashed, with its original bytes."""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

MAX_PIXELS = 60_000_000  # larger images are refused as decompression bombs
STORED_MAX_SIDE = 2048
_ORIENTATION_TAG = 0x0112
_HIGH_DEPTH_MODES = {"I", "I;16", "I;16B", "I;16L", "I;16N", "F"}


class PhotoError(ValueError):
    """A photo file that cannot be used, with the path and the reason."""


@dataclass(frozen=True)
class LoadedPhoto:
    rgb: np.ndarray  # uint8 H x W x 3, upright, long side at most STORED_MAX_SIDE
    original: bytes
    exif_orientation: int | None
    sha256: str


def check_inside(path: Path, root: Path) -> Path:
    """The resolved path, or PhotoError when it (or a symlink on the way) leaves ``root``."""
    resolved = path.resolve()
    if not resolved.is_relative_to(root.resolve()):
        raise PhotoError(f"{path}: resolves to {resolved}, outside the photo folder {root}")
    return resolved


def _to_rgb(im: Image.Image) -> Image.Image:
    if im.mode in _HIGH_DEPTH_MODES:
        values = np.asarray(im, dtype=np.float64)
        top = 65535.0 if values.max(initial=0.0) > 255 else 255.0
        im = Image.fromarray(np.clip(values * (255.0 / top) + 0.5, 0, 255).astype(np.uint8))
    if im.mode == "P":
        im = im.convert("RGBA" if "transparency" in im.info else "RGB")
    if im.mode in {"RGBA", "LA", "PA", "La", "RGBa"}:
        rgba = im.convert("RGBA")
        white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
        return Image.alpha_composite(white, rgba).convert("RGB")
    return im.convert("RGB")


def load_photo(path: Path, root: Path | None = None) -> LoadedPhoto:
    """Decode ``path`` (which must stay inside ``root`` when given) into a LoadedPhoto."""
    if root is not None:
        path = check_inside(path, root)
    try:
        original = path.read_bytes()
    except OSError as exc:
        raise PhotoError(f"{path}: cannot read ({exc})") from exc
    if not original:
        raise PhotoError(f"{path}: empty file")
    try:
        with Image.open(io.BytesIO(original)) as im:
            w, h = im.size
            if w * h > MAX_PIXELS:
                raise PhotoError(f"{path}: {w}x{h} is over {MAX_PIXELS:,} pixels")
            orientation = im.getexif().get(_ORIENTATION_TAG)
            im.draft("RGB", (STORED_MAX_SIDE, STORED_MAX_SIDE))  # JPEG: decode at reduced size
            upright = ImageOps.exif_transpose(im)
            upright.thumbnail((STORED_MAX_SIDE, STORED_MAX_SIDE), Image.Resampling.LANCZOS)
            rgb = np.asarray(_to_rgb(upright), dtype=np.uint8)
    except PhotoError:
        raise
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError) as exc:
        raise PhotoError(f"{path}: not a readable image ({exc})") from exc
    return LoadedPhoto(
        rgb=rgb,
        original=original,
        exif_orientation=int(orientation) if orientation is not None else None,
        sha256=hashlib.sha256(original).hexdigest(),
    )
