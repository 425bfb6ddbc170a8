"""Photo loading survives real-world files; folder scan, photos table and links are valid."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from schemas import validate
from tasks.photos import (
    Link,
    PhotoError,
    apply_overrides,
    link_by_retrieval,
    links_table,
    load_photo,
    photos_table,
    read_link_overrides,
    scan_photo_folder,
)


def _left_red_right_blue(w: int = 40, h: int = 20) -> np.ndarray:
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:, : w // 2] = (255, 0, 0)
    rgb[:, w // 2 :] = (0, 0, 255)
    return rgb


def test_exif_rotation_is_applied(tmp_path: Path) -> None:
    path = tmp_path / "rot.jpg"
    exif = Image.Exif()
    exif[0x0112] = 6  # stored sideways: display rotated 90 degrees clockwise
    Image.fromarray(_left_red_right_blue()).save(path, exif=exif, quality=95)
    photo = load_photo(path)
    assert photo.exif_orientation == 6
    assert photo.rgb.shape == (40, 20, 3)  # upright: portrait
    top, bottom = photo.rgb[2, 10], photo.rgb[-3, 10]
    assert top[0] > 200 and top[2] < 60  # the stored left (red) is now on top
    assert bottom[2] > 200 and bottom[0] < 60


@pytest.mark.parametrize(
    ("mode", "make"),
    [
        ("CMYK", lambda: Image.new("CMYK", (16, 8), (0, 255, 255, 0))),  # red
        ("I;16", lambda: Image.fromarray(np.full((8, 16), 65535, np.uint16))),
        ("RGBA", lambda: Image.new("RGBA", (16, 8), (255, 0, 0, 0))),  # transparent -> white
        ("P", lambda: Image.new("RGB", (16, 8), (0, 0, 255)).convert("P")),
        ("L", lambda: Image.new("L", (16, 8), 128)),
    ],
)
def test_modes_become_rgb(tmp_path: Path, mode: str, make: object) -> None:
    path = tmp_path / f"{mode.replace(';', '_')}.{'jpg' if mode == 'CMYK' else 'png'}"
    im = make()  # type: ignore[operator]
    im.save(path)
    photo = load_photo(path)
    assert photo.rgb.dtype == np.uint8 and photo.rgb.shape == (8, 16, 3)
    expected = {"CMYK": (255, 0, 0), "I;16": (255, 255, 255), "RGBA": (255, 255, 255),
                "P": (0, 0, 255), "L": (128, 128, 128)}[mode]
    np.testing.assert_allclose(photo.rgb[4, 8], expected, atol=3)


def test_large_photo_loads_downscaled_and_bombs_are_refused(tmp_path: Path) -> None:
    big = tmp_path / "big.png"
    Image.new("RGB", (7100, 7100), (10, 200, 30)).save(big)  # 50.4 Mpx, a small file
    photo = load_photo(big)
    assert photo.rgb.shape == (2048, 2048, 3)
    bomb = tmp_path / "bomb.png"
    Image.new("L", (8000, 8000), 0).save(bomb)  # 64 Mpx
    with pytest.raises(PhotoError, match="pixels"):
        load_photo(bomb)


def test_bad_files_raise_photo_error(tmp_path: Path) -> None:
    (tmp_path / "zero.jpg").write_bytes(b"")
    (tmp_path / "text.jpg").write_text("not an image")
    with pytest.raises(PhotoError, match="empty"):
        load_photo(tmp_path / "zero.jpg")
    with pytest.raises(PhotoError, match="not a readable image"):
        load_photo(tmp_path / "text.jpg")


def test_names_escaping_the_folder_are_refused(tmp_path: Path) -> None:
    root = tmp_path / "photos"
    (root / "train" / "mug").mkdir(parents=True)
    outside = tmp_path / "secret.png"
    Image.new("RGB", (4, 4)).save(outside)
    with pytest.raises(PhotoError, match="outside"):
        load_photo(root / "train" / "mug" / ".." / ".." / ".." / "secret.png", root=root)
    os.symlink(outside, root / "train" / "mug" / "link.png")
    with pytest.raises(PhotoError, match="outside"):
        scan_photo_folder(root)


def test_scan_and_photos_table(tmp_path: Path) -> None:
    root = tmp_path / "photos"
    for split, obj, colour in [("train", "mug", 10), ("train", "mug", 20), ("query", "cup", 30)]:
        (root / split / obj).mkdir(parents=True, exist_ok=True)
        Image.new("RGB", (8, 6), (colour, 0, 0)).save(root / split / obj / f"{colour}.png")
    Image.new("RGB", (8, 6), (10, 0, 0)).save(root / "train" / "mug" / "copy.png")
    entries = scan_photo_folder(root)
    assert [(e.split, e.object_name) for e in entries] == [("train", "mug")] * 3 + [
        ("query", "cup")
    ]
    result = photos_table(entries, "home", "f" * 64, added_ns=5)
    assert result.table.num_rows == 3
    assert [p.name for p in result.duplicates] == ["copy.png"]
    validate("photos", result.table)
    assert result.table.column("source_path").to_pylist()[0] == "train/mug/10.png"


def test_links(tmp_path: Path) -> None:
    crops = np.eye(4, dtype=np.float32)
    crop_instance = np.array([7, 7, 8, 9], np.int32)
    photos = {
        "mug": np.array([[0.9, 0.1, 0.1, 0.0]], np.float32),  # clearly instance 7
        "cup": np.array([[0.0, 0.0, 0.5, 0.48]], np.float32),  # 8 vs 9: too close
    }
    linking = link_by_retrieval(photos, crops, crop_instance, margin=0.1)
    assert [(link.object_name, link.instance_id) for link in linking.links] == [("mug", 7)]
    assert set(linking.unlinked) == {"cup"}

    csv_path = tmp_path / "links.csv"
    csv_path.write_text("object_name,instance_id\ncup,9\nmug,8\n")
    overrides = read_link_overrides(csv_path)
    assert overrides == [Link("cup", 9, None, "manual"), Link("mug", 8, None, "manual")]
    merged = apply_overrides(linking.links, overrides)
    table = links_table(merged, "home", "m1", "f" * 64)
    assert table.column("link_source").to_pylist() == ["manual", "manual"]
    csv_path.write_text("object_name,instance_id\ncup,nine\n")
    with pytest.raises(ValueError, match="bad row"):
        read_link_overrides(csv_path)
