"""import-crops on ETH-80 turned into robot crops and phone-like photos."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from schemas import validate
from tasks.import_crops import (
    CropDatasetError,
    degrade_like_robot,
    import_crop_dataset,
    make_eth80_crop_dataset,
)
from tests.conftest import require_data

INSTANCES = ["cup1", "cup2", "horse3"]


def test_degrade_makes_small_noisy_crops() -> None:
    rng = np.random.default_rng(0)
    sharp = np.zeros((256, 256, 3), np.uint8)
    sharp[64:192, 64:192] = 200
    out = degrade_like_robot(sharp, rng)
    assert out.dtype == np.uint8 and out.ndim == 3
    assert 60 <= max(out.shape[:2]) <= 120
    assert out[:20, :20].std() > 0.5  # sensor noise on the flat background


def test_import_eth80_subset(tmp_path: Path) -> None:
    eth80 = require_data("eth80")
    root = make_eth80_crop_dataset(eth80, tmp_path / "eth80-import", seed=0,
                                   instances=INSTANCES)
    imported = import_crop_dataset(root, "eth80", "a" * 64)
    crops = validate("crops", imported.crops)
    assert imported.instance_names == dict(enumerate(sorted(INSTANCES)))
    assert crops.num_rows == len(INSTANCES) * (41 - 5 - 8)
    assert set(crops.column("map_version").to_pylist()) == {"import-" + "a" * 12}
    assert crops.column("frame_idx").to_pylist() == list(range(crops.num_rows))
    assert crops.column("log_id").unique().to_pylist() == ["eth80-import"]
    assert all(b > 0 for b in crops.column("blur_score").to_pylist())
    photos = validate("photos", imported.photos)
    splits = photos.column("split").to_pylist()
    assert splits.count("train") == 15 and splits.count("query") == 24
    crop_views = {c.rsplit("/", 1)[1] for c in crops.column("crop_id").to_pylist()}
    photo_views = {Path(p).name for p in photos.column("source_path").to_pylist()}
    assert not crop_views & photo_views  # robot and photo views are disjoint
    links = validate("photo_links", imported.links).to_pylist()
    assert [(r["object_name"], r["instance_id"], r["link_source"]) for r in links] == [
        ("cup1", 0, "ground_truth"), ("cup2", 1, "ground_truth"), ("horse3", 2, "ground_truth")
    ]


def test_photo_instance_missing_from_robot_is_named(tmp_path: Path) -> None:
    (tmp_path / "robot" / "mug").mkdir(parents=True)
    Image.new("RGB", (8, 8)).save(tmp_path / "robot" / "mug" / "0.png")
    (tmp_path / "photos" / "query" / "vase").mkdir(parents=True)
    Image.new("RGB", (8, 8)).save(tmp_path / "photos" / "query" / "vase" / "0.png")
    with pytest.raises(CropDatasetError, match="vase"):
        import_crop_dataset(tmp_path, "home", "b" * 64)
