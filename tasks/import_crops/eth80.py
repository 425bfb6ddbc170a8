"""ETH-80 (80 real objects x 41 views) in the import layout: degraded robot crops, sharp photos."""

from __future__ import annotations

import io
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from tasks.import_crops.degrade import degrade_like_robot


def eth80_instances(eth80_root: Path) -> list[str]:
    return sorted(p.name for p in eth80_root.iterdir() if p.is_dir() and any(p.glob("*.jpg")))


def make_eth80_crop_dataset(
    eth80_root: Path,
    out: Path,
    seed: int,
    n_train_photos: int = 5,
    n_queries: int = 8,
    instances: Sequence[str] | None = None,
) -> Path:
    """Per instance, disjoint views: train and query photos (originals), the rest robot crops."""
    rng = np.random.default_rng(seed)
    for name in instances if instances is not None else eth80_instances(eth80_root):
        views = sorted((eth80_root / name).glob("*.jpg"))
        if len(views) <= n_train_photos + n_queries:
            raise ValueError(f"{eth80_root / name}: {len(views)} views, too few to split")
        order = rng.permutation(len(views))
        groups = {
            out / "photos" / "train" / name: order[:n_train_photos],
            out / "photos" / "query" / name: order[n_train_photos : n_train_photos + n_queries],
        }
        for folder, picks in groups.items():
            folder.mkdir(parents=True, exist_ok=True)
            for i in picks:
                shutil.copyfile(views[i], folder / views[i].name)
        robot = out / "robot" / name
        robot.mkdir(parents=True, exist_ok=True)
        for i in order[n_train_photos + n_queries :]:
            rgb = np.asarray(Image.open(views[i]).convert("RGB"))
            buf = io.BytesIO()
            Image.fromarray(degrade_like_robot(rgb, rng)).save(buf, format="JPEG", quality=95)
            (robot / views[i].name).write_bytes(buf.getvalue())
    return out
