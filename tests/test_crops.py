"""Boxes from instance masks, square crops with black padding, the GOAT size rule, selection."""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa

from tasks.crops import CropBox, boxes_from_mask, crop_score, encode_jpeg, select_best, square_crop
from tasks.crops.contact_sheet import LABEL_PX, contact_sheet


def test_boxes_follow_the_mask_and_apply_the_goat_rule() -> None:
    mask = np.zeros((120, 160), dtype=np.int32)
    mask[10:50, 20:60] = 3  # 40 x 40: kept
    mask[30:35, 25:30] = 0  # a hole: same box, fewer visible pixels
    mask[60:110, 100:112] = 7  # 12 px wide: under 15 px a side
    mask[70:100, 10:40] = 9  # 30 x 30 = 900 px: under 1000 px
    mask[90:120, 120:170] = 4  # 30 x 40 at the right edge: kept
    boxes = boxes_from_mask(mask)
    assert boxes == [
        CropBox(3, 20, 10, 60, 50, 40 * 40 - 25),
        CropBox(4, 120, 90, 160, 120, 30 * 40),
    ]
    assert boxes_from_mask(np.zeros((8, 8), dtype=np.int32)) == []
    assert [b.instance_id for b in boxes_from_mask(mask, min_side=10, min_area=500)] == [3, 4, 7, 9]


def test_square_crop_centres_on_the_box_and_pads_black() -> None:
    rgb = np.full((100, 200, 3), 200, dtype=np.uint8)
    inside = square_crop(rgb, CropBox(1, 50, 40, 90, 60, 800))  # 40 x 20 -> 40 x 40 from y 30
    assert inside.shape == (40, 40, 3)
    assert (inside == 200).all()

    edge = square_crop(rgb, CropBox(1, 0, 80, 20, 100, 400))  # 20 x 20 at the corner
    assert edge.shape == (20, 20, 3) and (edge == 200).all()

    tall = square_crop(rgb, CropBox(1, 190, 0, 200, 100, 1000))  # 10 x 100 at the right edge
    assert tall.shape == (100, 100, 3)
    # the square spans x 145..245: columns 55.. fall outside the image and are black
    assert (tall[:, :55] == 200).all()
    assert (tall[:, 55:] == 0).all()


def test_jpeg_round_trip() -> None:
    rgb = np.zeros((32, 32, 3), dtype=np.uint8)
    rgb[..., 0] = 255  # red
    decoded = cv2.imdecode(np.frombuffer(encode_jpeg(rgb), dtype=np.uint8), cv2.IMREAD_COLOR)
    assert decoded is not None and decoded.shape == (32, 32, 3)
    assert decoded[..., 2].mean() > 240 and decoded[..., 0].mean() < 15  # BGR on decode


def test_select_best_prefers_visible_and_sharp_crops() -> None:
    def box(inst: int, visible: int) -> CropBox:
        return CropBox(inst, 0, 0, 40, 40, visible)

    crops = [
        (box(2, 1500), 700.0),
        (box(1, 1200), 50.0),  # large but blurred
        (box(1, 1000), 900.0),
        (box(1, 400), 900.0),
        (box(2, 1500), 700.0),  # tie with the first: input order decides
    ]
    best = select_best(crops, n=2)
    assert [(b.instance_id, b.visible_px, blur) for b, blur in best] == [
        (1, 1000, 900.0),
        (1, 400, 900.0),
        (2, 1500, 700.0),
        (2, 1500, 700.0),
    ]
    assert best[2][0] is crops[0][0]
    assert crop_score(1000, 600.0) == crop_score(1000, 6000.0) > crop_score(1000, 100.0)
    assert crop_score(2000, 600.0) > crop_score(1000, 600.0)


def test_boxes_from_a_block_mask_equal_those_of_the_full_mask() -> None:
    from tasks.crops.boxes import boxes_from_block_mask

    rng = np.random.default_rng(3)
    small = np.zeros((240, 320), np.int32)
    for k in range(1, 12):
        y, x = int(rng.integers(0, 220)), int(rng.integers(0, 300))
        small[y : y + int(rng.integers(3, 60)), x : x + int(rng.integers(3, 60))] = k
    full = np.repeat(np.repeat(small, 2, axis=0), 2, axis=1)
    expected = boxes_from_mask(full, 15, 1000)
    assert expected, "the random scene should produce some boxes"
    assert boxes_from_block_mask(small, 2, 640, 480, 15, 1000) == expected


def test_contact_sheet_has_a_row_per_instance_most_crops_first() -> None:
    colours = {7: (0, 0, 255), 3: (0, 255, 0), 5: (255, 0, 0)}  # BGR
    counts = {7: 2, 3: 5, 5: 1}
    rows: dict[str, list[object]] = {"instance_id": [], "visible_px": [], "blur_score": [],
                                      "jpeg": []}
    for inst, n in counts.items():
        for k in range(n):
            tile = np.full((40, 40, 3), colours[inst], np.uint8)
            rows["instance_id"].append(inst)
            rows["visible_px"].append(1000 + k)
            rows["blur_score"].append(800.0)
            rows["jpeg"].append(cv2.imencode(".jpg", tile)[1].tobytes())
    sheet = cv2.imdecode(np.frombuffer(contact_sheet(pa.table(rows), per_instance=4, thumb_px=50),
                                       np.uint8), cv2.IMREAD_COLOR)
    assert sheet.shape == (30 + 3 * 50, LABEL_PX + 4 * 50, 3)
    for row, inst in enumerate((3, 7, 5)):  # 5, 2 and 1 crops
        y = 30 + row * 50 + 25
        first = sheet[y, LABEL_PX + 25].astype(int)
        assert np.abs(first - colours[inst]).max() < 40, (inst, first)
        if counts[inst] < 4:
            assert (sheet[y, LABEL_PX + counts[inst] * 50 + 25] > 240).all()  # blank after them
