"""Scoring a map against the seen surface of objects: what a frame saw counts, the far side and
occluded parts do not."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pytest

from tasks.benchmark.ground_truth import (
    WorldTruth,
    crop_label_accuracy,
    crop_view_frames,
    observed_samples,
    recall_by_crop_views,
)
from tasks.world.ground_truth import MASK_OFFSET

W, H, F = 64, 48, 60.0
K = (F, F, W / 2, H / 2)


def _ply(path: Path, pts: np.ndarray) -> None:
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\n"
              "property float x\nproperty float y\nproperty float z\nend_header\n")
    path.write_bytes(header.encode() + pts.astype("<f4").tobytes())


def _square(z: float, half: float = 0.1, n: int = 21) -> np.ndarray:
    g = np.linspace(-half, half, n)
    x, y = np.meshgrid(g, g)
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)


def _world(root: Path) -> None:
    """A thin box (front face at 1.0 m, back face at 1.06 m) in front of a camera at the
    origin looking along +z, and a second object hidden behind it."""
    gt = root / "gt"
    (gt / "points").mkdir(parents=True)
    (gt / "masks").mkdir()
    _ply(gt / "points" / "box.ply", np.concatenate([_square(1.0), _square(1.06)]))
    _ply(gt / "points" / "hidden.ply", _square(1.5, half=0.05))
    objects = [{"id": 0, "name": "box", "points": "gt/points/box.ply", "is_target": True},
               {"id": 1, "name": "hidden", "points": "gt/points/hidden.ply", "is_target": False}]
    (gt / "objects.json").write_text(json.dumps(objects))
    keys = [f"m{r}{c}" for r in range(4) for c in range(4)]
    with (gt / "camera_poses.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "stamp_ns", *keys])
        w.writerow([0, 1000, *np.eye(4).ravel().tolist()])
    mask = np.zeros((H, W), np.uint16)
    half_px = int(F * 0.1 / 1.0)
    mask[H // 2 - half_px : H // 2 + half_px + 1, W // 2 - half_px : W // 2 + half_px + 1] = (
        0 + MASK_OFFSET
    )
    cv2.imwrite(str(gt / "masks" / "000000.png"), mask)


def test_front_face_is_seen_back_face_and_occluded_object_are_not(tmp_path: Path) -> None:
    _world(tmp_path)
    truth = WorldTruth(tmp_path)
    depth = np.zeros((H, W), np.float32)
    depth[truth.mask(0) == 0] = 1.0  # the sensor measures the front face
    seen = observed_samples(truth, {0: depth}, K, voxel_size=0.02)
    box = truth.points(0)
    front = box[:, 2] < 1.03
    assert seen[0][front].mean() > 0.8
    assert not seen[0][~front].any()  # same pixels, 6 cm behind the measured depth
    assert not seen[1].any()  # its pixels show the box


def test_without_depth_readings_nothing_counts_as_seen(tmp_path: Path) -> None:
    _world(tmp_path)
    truth = WorldTruth(tmp_path)
    seen = observed_samples(truth, {0: np.zeros((H, W), np.float32)}, K, voxel_size=0.02)
    assert not seen[0].any() and not seen[1].any()


def test_crop_view_frames_applies_the_size_rule_to_object_boxes(tmp_path: Path) -> None:
    _world(tmp_path)
    truth = WorldTruth(tmp_path)  # the box's mask is 13 x 13 px; "hidden" is never in view
    assert crop_view_frames(truth, [1000, 2000], min_side=13, min_area=169) == {0: 1, 1: 0}
    assert crop_view_frames(truth, [1000], min_side=14, min_area=1)[0] == 0
    assert crop_view_frames(truth, [1000], min_side=1, min_area=170)[0] == 0


def test_recall_is_split_by_how_often_objects_are_shown_at_crop_size() -> None:
    matched = {"matches": [(7, 0, 0.5), (8, 2, 0.4)], "objects": [0, 1, 2, 3]}
    split = recall_by_crop_views(matched, {0: 5, 1: 3, 2: 1, 3: 0}, min_frames=3)
    assert split["shown"] == {"n_objects": 2, "recall": 0.5}
    assert split["rarely_shown"] == {"n_objects": 2, "recall": 0.5}
    nothing_shown = recall_by_crop_views(matched, {}, min_frames=1)
    assert nothing_shown["shown"] == {"n_objects": 0, "recall": 0.0}
    assert nothing_shown["rarely_shown"]["n_objects"] == 4


def _crops(rows: list[tuple[int, int, tuple[int, int, int, int]]]) -> pa.Table:
    """Crops as (stamp_ns, instance_id, (x0, y0, x1, y1))."""
    return pa.table({
        "stamp_ns": [r[0] for r in rows],
        "instance_id": [r[1] for r in rows],
        **{k: [r[2][i] for r in rows] for i, k in enumerate(("x0", "y0", "x1", "y1"))},
    })


def test_crop_labels_are_right_only_for_the_instance_matched_to_the_boxs_object(
    tmp_path: Path,
) -> None:
    _world(tmp_path)
    truth = WorldTruth(tmp_path)
    on_box = (W // 2 - 8, H // 2 - 8, W // 2 + 8, H // 2 + 8)  # the box's mask and a margin
    crops = _crops([(1000, 5, on_box), (1000, 6, on_box), (1000, 7, on_box),
                    (1000, 5, (0, 0, 6, 6))])
    graded = crop_label_accuracy(truth, crops, {5: 0, 6: 1})
    assert graded["correctly_labelled"] == 1
    assert graded["accuracy"] == 0.25
    assert graded["wrong"] == {"no_object_in_box": 1, "instance_unmatched": 1,
                               "another_object": 1}
    with pytest.raises(KeyError, match="stamp 2000"):
        crop_label_accuracy(truth, _crops([(2000, 5, on_box)]), {5: 0})
