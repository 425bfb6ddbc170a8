"""Segmentation: synthetic tabletop, real 7-Scenes frames, FastSAM adapter, label PNGs."""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from tasks.frame_codec import decode_rgb
from tasks.segment import SegmentConfig, Segmenter, labels_to_png, png_to_labels, segment_frame
from tasks.segment.fastsam import masks_to_labels
from tests.conftest import require_data

INTRINSICS = (585.0, 585.0, 320.0, 240.0)
SHAPE = (480, 640)


@dataclass(frozen=True)
class Tabletop:
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    objects: NDArray[np.int32]  # 0 = plane or background, k = k-th object's visible pixels
    object_count: int
    camera_to_world: NDArray[np.float64]


def _look_at(eye: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([right, np.cross(forward, right), forward], axis=1)
    pose[:3, 3] = eye
    return pose


def _render(
    meshes: list[tuple[Any, tuple[int, int, int]]], pose: NDArray[np.float64]
) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.int32]]:
    """Colour (flat colours plus noise), z-depth (1 mm noise, 0 where no mesh is hit) and the
    index of the mesh seen at each pixel (the first mesh's pixels and misses are 0)."""
    from tasks.o3d import o3d

    scene = o3d.t.geometry.RaycastingScene()
    for mesh, _ in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    fx, fy, cx, cy = INTRINSICS
    v, u = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]].astype(np.float64)
    rays_cam = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)
    rays = np.concatenate(
        [np.broadcast_to(pose[:3, 3], rays_cam.shape), rays_cam @ pose[:3, :3].T], axis=-1
    )
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    depth = hit["t_hit"].numpy()  # z-depth: the camera-frame rays have unit z
    ids = hit["geometry_ids"].numpy().astype(np.int64)
    missed = ~np.isfinite(depth)
    ids[missed] = 0
    depth = np.where(missed, 0.0, depth).astype(np.float32)
    rng = np.random.default_rng(0)
    depth += np.where(missed, 0, rng.normal(0, 0.001, depth.shape)).astype(np.float32)
    palette = np.stack([np.array(colour) for _, colour in meshes])
    rgb = np.clip(palette[ids] + rng.normal(0, 4, (*SHAPE, 3)), 0, 255).astype(np.uint8)
    return rgb, depth, np.where(missed, 0, ids).astype(np.int32)


def _box(
    lo: tuple[float, float, float], hi: tuple[float, float, float]
) -> Any:
    from tasks.o3d import o3d

    size = np.subtract(hi, lo)
    return o3d.geometry.TriangleMesh.create_box(*size).translate(lo)


@pytest.fixture(scope="module")
def tabletop() -> Tabletop:
    """A 2 m table top (z = 0) with boxes, cylinders and a flat book, seen from 0.8 m above."""
    from tasks.o3d import o3d

    legacy = o3d.geometry.TriangleMesh
    table = legacy.create_box(2.0, 2.0, 0.05).translate((-1.0, -0.6, -0.05))
    objects = [
        (legacy.create_box(0.2, 0.15, 0.25).translate((-0.05, 0.35, 0.0)), (200, 40, 40)),
        (legacy.create_cylinder(0.05, 0.12).translate((-0.35, 0.2, 0.06)), (40, 60, 200)),
        (legacy.create_box(0.08, 0.08, 0.3).translate((0.3, 0.15, 0.0)), (230, 230, 230)),
        (legacy.create_cylinder(0.04, 0.1).translate((0.15, -0.05, 0.05)), (30, 30, 30)),
        (legacy.create_box(0.22, 0.28, 0.015).translate((-0.3, -0.2, 0.0)), (120, 30, 140)),
    ]
    meshes = [(table, (170, 120, 70)), *objects]
    pose = _look_at(np.array([0.0, -0.9, 0.8]), np.array([0.0, 0.15, 0.0]))
    rgb, depth, object_ids = _render(meshes, pose)
    return Tabletop(rgb, depth, object_ids, len(objects), pose)


@pytest.mark.parametrize("use_pose", [True, False], ids=["gravity-from-pose", "gravity-from-depth"])
def test_tabletop_objects_become_one_segment_each(tabletop: Tabletop, use_pose: bool) -> None:
    pose = tabletop.camera_to_world if use_pose else None
    labels = segment_frame(tabletop.rgb, tabletop.depth, INTRINSICS, SegmentConfig(), pose)

    assert labels.dtype == np.int32 and labels.shape == SHAPE
    assert labels.max() == tabletop.object_count
    matched = set()
    for obj in range(1, tabletop.object_count + 1):
        truth = tabletop.objects == obj
        segment = int(np.bincount(labels[truth]).argmax())
        assert segment > 0, f"object {obj} was left unlabelled"
        predicted = labels == segment
        iou = (truth & predicted).sum() / (truth | predicted).sum()
        assert iou >= 0.8, f"object {obj}: IoU {iou:.2f}"
        matched.add(segment)
    assert len(matched) == tabletop.object_count
    plane = tabletop.objects == 0
    assert (labels[plane] == 0).mean() > 0.98


def test_objects_stay_whole_with_holes_in_their_depth(tabletop: Tabletop) -> None:
    """Far or dark objects lose depth readings in scattered pixels; a hole is no boundary, so
    each object still comes out as one segment covering most of its readings (0.74-0.84 here;
    when the pixels next to a hole counted as boundaries, 0.18-0.62 in up to 20 pieces)."""
    rng = np.random.default_rng(1)
    depth = np.where(rng.random(SHAPE) < 0.2, 0.0, tabletop.depth).astype(np.float32)
    labels = segment_frame(
        tabletop.rgb, depth, INTRINSICS, SegmentConfig(), tabletop.camera_to_world
    )
    for obj in range(1, tabletop.object_count + 1):
        seen = (tabletop.objects == obj) & (depth > 0)
        counts = np.bincount(labels[seen])
        counts[0] = 0
        assert counts.max() / seen.sum() >= 0.7, f"object {obj}: {counts.max() / seen.sum():.2f}"


def test_a_thin_object_losing_its_silhouette_depth_is_kept_when_grown_over_it() -> None:
    """A 1.5 cm pole (7-8 px wide) whose silhouette a depth camera drops (2 px each side of the
    edge, as at real depth steps): what is left fails the thickness rule, unless segments grow
    over the missing depth before it is applied. Grown, the segment's pixels with depth are the
    pole's, so the map gets nothing more than the pole."""
    from tasks.o3d import o3d

    legacy = o3d.geometry.TriangleMesh
    table = legacy.create_box(2.0, 2.0, 0.05).translate((-1.0, -0.6, -0.05))
    pole = legacy.create_box(0.015, 0.015, 0.25).translate((0.0, 0.15, 0.0))
    pose = _look_at(np.array([0.0, -1.0, 0.6]), np.array([0.0, 0.15, 0.1]))
    rgb, depth, ids = _render([(table, (170, 120, 70)), (pole, (230, 230, 230))], pose)
    on_pole = (ids == 1).astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    outside = cv2.dilate(on_pole, kernel, iterations=2)
    silhouette = outside > cv2.erode(on_pole, kernel, iterations=2)
    depth = np.where(silhouette, 0.0, depth).astype(np.float32)
    seen = (ids == 1) & (depth > 0)
    assert seen.sum() > 300

    plain = segment_frame(rgb, depth, INTRINSICS, SegmentConfig(), pose)
    assert (plain[seen] > 0).mean() < 0.05
    grown = segment_frame(rgb, depth, INTRINSICS, SegmentConfig(grow_over_missing_depth=True), pose)
    segment = int(np.bincount(grown[seen]).argmax())
    assert segment > 0 and (grown[seen] == segment).mean() > 0.95
    with_depth = (grown == segment) & (depth > 0)
    assert (ids[with_depth] == 1).mean() > 0.95


def _shelf_with_bottle(
    bottle_colour: tuple[int, int, int],
) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.bool_], NDArray[np.float64]]:
    """A red open cabinet seen from 1.6 m at 0.8 m height, a bottle standing on the front edge
    of a board above the camera: the bottle's front is flush with the board's, so no depth step
    or crease parts them. Returns colour, depth, the bottle's pixels and the camera pose."""
    from tasks.o3d import o3d

    red = (190, 40, 40)
    cabinet = [
        _box((-0.45, 0.15, 0.0), (0.45, 0.17, 1.4)),  # back
        _box((-0.47, -0.15, 0.0), (-0.45, 0.17, 1.4)),  # sides
        _box((0.45, -0.15, 0.0), (0.47, 0.17, 1.4)),
        _box((-0.45, -0.15, 0.86), (0.45, 0.15, 0.9)),  # boards
        _box((-0.45, -0.15, 0.3), (0.45, 0.15, 0.34)),
        _box((-0.47, -0.15, 1.4), (0.47, 0.17, 1.42)),  # top
    ]
    bottle = o3d.geometry.TriangleMesh.create_cylinder(0.035, 0.2).translate((0.1, -0.115, 1.0))
    meshes = [(m, red) for m in cabinet] + [(bottle, bottle_colour)]
    pose = _look_at(np.array([0.0, -1.6, 0.8]), np.array([0.0, 0.0, 0.8]))
    rgb, depth, ids = _render(meshes, pose)
    return rgb, depth, ids == len(cabinet), pose


def test_an_object_touching_furniture_flush_is_cut_out_of_it_by_colour() -> None:
    """Depth and normals leave the bottle part of the cabinet, a candidate too big to be an
    object; cut again by colour, the bottle comes out whole and the cabinet gives no segment.
    Without the second cut the bottle is lost with the cabinet."""
    rgb, depth, bottle, pose = _shelf_with_bottle((40, 60, 200))
    furniture = ~bottle & (depth > 0)
    labels = segment_frame(rgb, depth, INTRINSICS, SegmentConfig(), pose)
    segment = int(np.bincount(labels[bottle]).argmax())
    assert segment > 0
    found = labels == segment
    assert (found & bottle).sum() / (found | bottle).sum() >= 0.8
    assert (labels[furniture] > 0).mean() < 0.005

    whole = segment_frame(rgb, depth, INTRINSICS, SegmentConfig(recut_colour_edge=None), pose)
    assert np.bincount(whole[bottle]).argmax() == 0


def test_a_piece_of_furniture_colour_stays_furniture() -> None:
    """The same bottle in the cabinet's colour is not told apart from it: the second cut gives
    exactly what the first alone gives."""
    rgb, depth, _, pose = _shelf_with_bottle((185, 45, 45))
    labels = segment_frame(rgb, depth, INTRINSICS, SegmentConfig(), pose)
    first_only = segment_frame(rgb, depth, INTRINSICS, SegmentConfig(recut_colour_edge=None), pose)
    assert np.array_equal(labels, first_only)


def _sevenscenes_frame(index: int) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    root = require_data("sevenscenes-redkitchen")
    bgr = cv2.imread(str(root / f"frame-{index:06d}.color.jpg"))
    depth = cv2.imread(str(root / f"frame-{index:06d}.depth.png"), cv2.IMREAD_UNCHANGED)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth.astype(np.float32) / 1000.0


@pytest.mark.parametrize("index", [0, 300, 500])
def test_sevenscenes_segment_count_is_sane(index: int) -> None:
    rgb, depth = _sevenscenes_frame(index)
    labels = Segmenter(SegmentConfig(world_z_up=False))(rgb, depth, INTRINSICS)
    assert 3 <= labels.max() <= 60
    assert (labels > 0).mean() < 0.5


def test_sevenscenes_mug_and_magazine_are_separate() -> None:
    rgb, depth = _sevenscenes_frame(300)
    labels = Segmenter(SegmentConfig(world_z_up=False))(rgb, depth, INTRINSICS)
    mug, magazine, table = labels[235, 75], labels[360, 260], labels[420, 420]
    assert mug > 0 and magazine > 0 and mug != magazine
    assert table == 0


def _disc(centre: tuple[int, int], radius: int, shape: tuple[int, int] = SHAPE) -> NDArray[Any]:
    mask = np.zeros(shape, np.float32)
    cv2.circle(mask, centre, radius, 1.0, -1)
    return mask


def test_colour_decoded_at_working_resolution_segments_like_the_full_image() -> None:
    """segment_log decodes JPEGs at 1/downscale; the labels barely move."""
    root = require_data("sevenscenes-redkitchen")
    jpeg = (root / "frame-000000.color.jpg").read_bytes()
    _, depth = _sevenscenes_frame(0)
    full = segment_frame(decode_rgb(jpeg), depth, INTRINSICS, SegmentConfig(world_z_up=False))
    half = segment_frame(decode_rgb(jpeg, 2), depth, INTRINSICS, SegmentConfig(world_z_up=False))
    assert half.shape == full.shape
    assert abs(int(half.max()) - int(full.max())) <= 1
    assert ((half > 0) == (full > 0)).mean() > 0.97
    with pytest.raises(ValueError, match="differ in size"):
        segment_frame(decode_rgb(jpeg, 4), depth, INTRINSICS, SegmentConfig(world_z_up=False))


def test_fastsam_adapter_filters_and_resolves_overlaps() -> None:
    structure = np.zeros(SHAPE, dtype=bool)
    structure[400:] = True  # floor
    big = np.zeros(SHAPE, np.float32)
    big[100:300, 100:400] = 0.9
    masks = np.stack([
        _disc((500, 100), 40),  # a separate object
        big,  # a book ...
        _disc((250, 200), 30),  # ... with a mug standing on it
        np.ones(SHAPE, np.float32),  # the whole image
        _disc((50, 50), 3),  # speck
        _disc((320, 440), 60),  # mostly floor
        _disc((600, 300), 30),  # low confidence
    ])
    confidences = np.array([0.9, 0.8, 0.7, 0.95, 0.9, 0.9, 0.1], np.float32)

    labels = masks_to_labels(masks, confidences, structure, SegmentConfig())

    assert labels.max() == 3
    book, mug, other = labels[120, 120], labels[200, 250], labels[100, 500]
    assert len({book, mug, other}) == 3 and 0 not in {book, mug, other}
    assert labels[440, 320] == 0 and labels[50, 50] == 0 and labels[300, 600] == 0


def test_fastsam_adapter_resizes_low_resolution_masks() -> None:
    masks = _disc((100, 60), 30, (240, 320))[None]
    labels = masks_to_labels(masks, np.array([0.9], np.float32), np.zeros(SHAPE, bool),
                             SegmentConfig())
    assert labels[120, 200] == 1 and labels[0, 0] == 0


class _FakeTensor:
    def __init__(self, array: NDArray[Any]) -> None:
        self._array = array

    def cpu(self) -> _FakeTensor:
        return self

    def numpy(self) -> NDArray[Any]:
        return self._array


def test_segmenter_runs_fastsam_through_ultralytics_api(
    tabletop: Tabletop, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    weights = tmp_path / "FastSAM-s.pt"
    weights.write_bytes(b"")
    masks = np.stack([(tabletop.objects == k).astype(np.float32) for k in (1, 2)] +
                     [(tabletop.objects == 0).astype(np.float32)])
    result = types.SimpleNamespace(
        masks=types.SimpleNamespace(data=_FakeTensor(masks)),
        boxes=types.SimpleNamespace(conf=_FakeTensor(np.array([0.9, 0.8, 0.9], np.float32))),
    )

    class FakeFastSAM:
        def __init__(self, path: str) -> None:
            assert path == str(weights)

        def __call__(self, image: NDArray[np.uint8], **kwargs: Any) -> list[Any]:
            assert image.shape == (*SHAPE, 3) and kwargs["retina_masks"]
            return [result]

    monkeypatch.setitem(sys.modules, "ultralytics", types.SimpleNamespace(FastSAM=FakeFastSAM))
    config = SegmentConfig(method="fastsam", fastsam_weights=weights)
    labels = Segmenter(config)(tabletop.rgb, tabletop.depth, INTRINSICS, tabletop.camera_to_world)

    assert labels.max() == 2  # the table mask lies on the support plane and is dropped
    assert labels[tabletop.objects == 1].min() > 0 and labels[tabletop.objects == 2].min() > 0


def test_fastsam_without_ultralytics_names_the_package(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    weights = tmp_path / "FastSAM-s.pt"
    weights.write_bytes(b"")
    monkeypatch.setitem(sys.modules, "ultralytics", None)
    with pytest.raises(ModuleNotFoundError, match="ultralytics"):
        Segmenter(SegmentConfig(method="fastsam", fastsam_weights=weights))


def test_fastsam_weights_missing_or_unset(tmp_path: Path) -> None:
    missing = tmp_path / "absent.pt"
    with pytest.raises(FileNotFoundError, match=r"absent\.pt"):
        Segmenter(SegmentConfig(method="fastsam", fastsam_weights=missing))
    with pytest.raises(ValueError, match="fastsam_weights"):
        Segmenter(SegmentConfig(method="fastsam"))


def test_label_png_round_trip() -> None:
    labels = np.random.default_rng(0).integers(0, 70000, (48, 64)).astype(np.int32) % 65536
    restored = png_to_labels(labels_to_png(labels))
    assert restored.dtype == np.int32
    np.testing.assert_array_equal(restored, labels)
    with pytest.raises(ValueError):
        labels_to_png(np.full((2, 2), 70000, np.int32))
