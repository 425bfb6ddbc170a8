"""Instance map on a synthetic table-top scene rendered with open3d ray casting.

Segment ids are permuted in every frame and some segments are dropped or split, so the map has
to carry identities itself. A board (background, never a segment) hides one object from some
poses, which is what the depth check in render_instance_mask is for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pytest
from numpy.typing import NDArray

from tasks.frame_codec import encode_depth_mm, poses_by_frame
from tasks.mapping import InstanceMap, MapConfig, render_instance_mask
from tasks.mapping.build import LogForMap
from tasks.mapping.build import build_map as build_map_from_logs
from tasks.mapping.evaluate import match_instances
from tasks.mapping.observation import OUTLINE_GAP_PX
from tasks.mapping.voxel_keys import lookup, pack, unpack, voxel_indices
from tasks.o3d import o3d
from tasks.segment.labels_io import labels_to_png
from tasks.transforms import matrix_to_pose7

W, H = 640, 480
INTRINSICS = (525.0, 525.0, 319.5, 239.5)
TABLE_TOP = 0.72
HIDDEN = 6  # object id of the one the board hides


@dataclass
class Scene:
    raycaster: o3d.t.geometry.RaycastingScene
    geometry_label: NDArray[np.int32]  # geometry id -> object id (0 background)
    object_points: dict[int, NDArray[np.float64]]


def _box(
    size: tuple[float, float, float], centre: tuple[float, float, float]
) -> o3d.geometry.TriangleMesh:
    mesh = o3d.geometry.TriangleMesh.create_box(*size)
    mesh.translate(np.asarray(centre) - np.asarray(size) / 2)
    return mesh


def _cylinder(radius: float, height: float, x: float, y: float) -> o3d.geometry.TriangleMesh:
    mesh = o3d.geometry.TriangleMesh.create_cylinder(radius, height, resolution=32)
    mesh.translate((x, y, TABLE_TOP + height / 2))
    return mesh


def _on_table(size: tuple[float, float, float], x: float, y: float) -> o3d.geometry.TriangleMesh:
    return _box(size, (x, y, TABLE_TOP + size[2] / 2))


def build_scene() -> Scene:
    background = [
        _box((4.0, 4.0, 0.02), (0.0, 0.0, -0.01)),  # floor
        _box((1.2, 0.8, 0.04), (0.0, 0.0, TABLE_TOP - 0.02)),  # table top
        _box((0.3, 0.02, 0.35), (0.38, -0.14, TABLE_TOP + 0.175)),  # board in front of object 6
    ]
    objects = {
        1: _on_table((0.12, 0.08, 0.16), -0.35, 0.15),
        2: _cylinder(0.04, 0.12, -0.1, 0.2),
        3: _on_table((0.06, 0.06, 0.22), 0.15, 0.18),
        4: _cylinder(0.05, 0.09, -0.25, -0.2),
        5: _on_table((0.16, 0.1, 0.05), 0.0, -0.1),
        HIDDEN: _on_table((0.07, 0.07, 0.1), 0.38, -0.05),
    }
    raycaster = o3d.t.geometry.RaycastingScene()
    labels = []
    for mesh in background:
        raycaster.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        labels.append(0)
    points = {}
    for obj, mesh in objects.items():
        raycaster.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        labels.append(obj)
        pts = sample_surface(mesh, 20000, np.random.default_rng(obj))
        points[obj] = pts[pts[:, 2] > TABLE_TOP + 0.003]  # the resting face is never seen
    return Scene(raycaster, np.asarray(labels, dtype=np.int32), points)


def sample_surface(
    mesh: o3d.geometry.TriangleMesh, n: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    corners = np.asarray(mesh.vertices)[np.asarray(mesh.triangles)]
    area = np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    tri = rng.choice(len(corners), size=n, p=area / area.sum())
    a, b = rng.random((2, n, 1))
    flip = (a + b) > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    c = corners[tri]
    return np.asarray(c[:, 0] + a * (c[:, 1] - c[:, 0]) + b * (c[:, 2] - c[:, 0]), dtype=np.float64)


def look_at(eye: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """camera_to_world for an optical frame (x right, y down, z forward) in a z-up world."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, (0.0, 0.0, 1.0))
    x /= np.linalg.norm(x)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    t[:3, 3] = eye
    return t


def orbit_pose(angle: float, radius: float = 1.4, height: float = 1.35) -> NDArray[np.float64]:
    eye = np.array([radius * np.cos(angle), radius * np.sin(angle), height])
    return look_at(eye, np.array([0.0, 0.0, TABLE_TOP]))


def render_gt(
    scene: Scene, pose: NDArray[np.float64]
) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
    fx, fy, cx, cy = INTRINSICS
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    dirs = np.stack([(uu - cx) / fx, (vv - cy) / fy, np.ones((H, W))], -1) @ pose[:3, :3].T
    rays = np.concatenate([np.broadcast_to(pose[:3, 3], dirs.shape), dirs], -1).astype(np.float32)
    hit = scene.raycaster.cast_rays(o3d.core.Tensor.from_numpy(rays))
    depth = hit["t_hit"].numpy()
    found = np.isfinite(depth)
    geometry = np.where(found, hit["geometry_ids"].numpy(), 0).astype(np.int64)
    labels = np.where(found, scene.geometry_label[geometry], 0).astype(np.int32)
    return labels, np.where(found, depth, 0.0).astype(np.float32)


def corrupt(labels: NDArray[np.int32], rng: np.random.Generator) -> NDArray[np.int32]:
    """Random segment ids per frame; some objects dropped, some split in two down the middle."""
    out = np.zeros_like(labels)
    ids = [int(i) for i in np.unique(labels) if i > 0]
    fresh = iter(rng.permutation(np.arange(1, 2 * len(ids) + 1)).tolist())
    for obj in ids:
        if rng.random() < 0.15:
            continue
        region = labels == obj
        out[region] = next(fresh)
        if rng.random() < 0.2:
            cols = np.nonzero(region)[1]
            out[region & (np.arange(labels.shape[1]) > np.median(cols))[None, :]] = next(fresh)
    return out


N_FRAMES = 30
Frame = tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.float64]]


@pytest.fixture(scope="module")
def scene() -> Scene:
    return build_scene()


@pytest.fixture(scope="module")
def frames(scene: Scene) -> list[Frame]:
    out = []
    for k in range(N_FRAMES):
        pose = orbit_pose(2 * np.pi * k / N_FRAMES)
        labels, depth = render_gt(scene, pose)
        out.append((labels, depth, pose))
    return out


def build_map(
    frames: list[Frame], seed: int = 0, config: MapConfig | None = None
) -> tuple[InstanceMap, list[dict[int, int]]]:
    rng = np.random.default_rng(seed)
    m = InstanceMap(config or MapConfig())
    returned = []
    for labels, depth, pose in frames:
        segments = corrupt(labels, rng)
        returned.append(m.integrate(segments, depth, INTRINSICS, pose))
    m.finalize()
    return m, returned


@pytest.fixture(scope="module")
def built(frames: list[Frame]) -> InstanceMap:
    return build_map(frames)[0]


def gt_voxels(scene: Scene, voxel_size: float) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    ijk = [voxel_indices(p, voxel_size) for p in scene.object_points.values()]
    ids = [
        np.full(len(v), obj, dtype=np.int32)
        for obj, v in zip(scene.object_points, ijk, strict=True)
    ]
    return np.concatenate(ijk), np.concatenate(ids)


def test_map_recovers_one_instance_per_object(scene: Scene, built: InstanceMap) -> None:
    ijk, ids = built.instance_voxels()
    gt_ijk, gt_ids = gt_voxels(scene, built.config.voxel_size)
    result = match_instances(ijk, ids, gt_ijk, gt_ids, built.config.voxel_size)
    print(result)
    assert result["precision"] == 1.0
    assert result["recall"] == 1.0
    assert result["mean_iou"] >= 0.6
    assert sorted(s.instance_id for s in built.instances()) == list(
        range(1, len(scene.object_points) + 1)
    )


def gt_to_instance(scene: Scene, built: InstanceMap) -> dict[int, int]:
    ijk, ids = built.instance_voxels()
    gt_ijk, gt_ids = gt_voxels(scene, built.config.voxel_size)
    matches = match_instances(ijk, ids, gt_ijk, gt_ids, built.config.voxel_size)["matches"]
    return {g: m for m, g, _ in matches}


def test_instances_longer_than_the_limit_are_dropped_as_structure(
    scene: Scene, frames: list[Frame]
) -> None:
    # Object 3 is 0.22 m tall; every other object is at most 0.16 m on any side.
    short, _ = build_map(frames, config=MapConfig(max_instance_extent_m=0.2))
    kept = set(gt_to_instance(scene, short))
    assert kept == set(scene.object_points) - {3}
    ijk, ids = short.instance_voxels()
    for inst in np.unique(ids):
        span = ijk[ids == inst].max(axis=0) - ijk[ids == inst].min(axis=0) + 1
        assert span.max() * short.config.voxel_size <= 0.2 + 1e-9


PATCH = ((0.3, 0.5), (0.15, 0.35))  # x and y range of a bare stretch of the table top


TableRegion = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.bool_]]


def with_table_segment(labels: NDArray[np.int32], depth: NDArray[np.float32],
                       pose: NDArray[np.float64], region: TableRegion) -> NDArray[np.int32]:
    """The labels with the bare table top where ``region(x, y)`` holds as one more segment, as a
    segmentation that cut a surface at a colour edge would give; it runs on flush with the table
    all round."""
    fx, fy, cx, cy = INTRINSICS
    v, u = np.mgrid[0:H, 0:W]
    cam = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], axis=-1)
    world = cam @ pose[:3, :3].T + pose[:3, 3]
    inside = (depth > 0) & (np.abs(world[..., 2] - TABLE_TOP) < 0.005)
    inside &= region(world[..., 0], world[..., 1])
    return np.where(inside & (labels == 0), labels.max(initial=0) + 1, labels).astype(np.int32)


def in_patch(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.bool_]:
    (x0, x1), (y0, y1) = PATCH
    return (x > x0) & (x < x1) & (y > y0) & (y < y1)


def test_a_patch_cut_out_of_a_surface_is_dropped_but_objects_stay(
    scene: Scene, frames: list[Frame]
) -> None:
    maps = {}
    for rule in (None, 0.2):
        rng = np.random.default_rng(0)
        m = InstanceMap(MapConfig(min_outline_steps=rule))
        for labels, depth, pose in frames:
            patched = with_table_segment(corrupt(labels, rng), depth, pose, in_patch)
            m.integrate(patched, depth, INTRINSICS, pose)
        m.finalize()
        maps[rule] = m

    def patch_instances(m: InstanceMap) -> list[int]:
        return [s.instance_id for s in m.instances()
                if in_patch(np.array(s.centroid[0]), np.array(s.centroid[1]))]

    everything = maps[None]
    patch = patch_instances(everything)
    assert len(patch) == 1  # without the rule the patch is an "object"
    assert set(gt_to_instance(scene, everything)) == set(scene.object_points)
    shares = everything.outline_step_share()
    objects = [v for i, v in shares.items() if i != patch[0]]
    # flush all round, though the table's depth grows fast at the camera's grazing angle
    assert shares[patch[0]] == 0.0
    assert all(v is not None and v > 0.3 for v in objects), shares
    dropped = maps[0.2]
    assert patch_instances(dropped) == []
    assert set(gt_to_instance(scene, dropped)) == set(scene.object_points)
    assert len(dropped.instances()) == len(everything.instances()) - 1


def test_segment_ids_map_to_one_instance_per_object(frames: list[Frame]) -> None:
    rng = np.random.default_rng(1)
    m = InstanceMap(MapConfig())
    seen: dict[int, set[int]] = {}
    for k, (labels, depth, pose) in enumerate(frames):
        segments = corrupt(labels, rng)
        for seg, inst in m.integrate(segments, depth, INTRINSICS, pose).items():
            obj = int(np.bincount(labels[segments == seg]).argmax())
            if k >= 3:
                seen.setdefault(obj, set()).add(inst)
    assert all(len(ids) == 1 for ids in seen.values()), seen
    assert len({next(iter(ids)) for ids in seen.values()}) == len(seen)


def test_rendered_mask_matches_ground_truth(scene: Scene, built: InstanceMap) -> None:
    """IoU >= 0.8 for objects of 2000+ visible px; smaller ones (30 x 30 to 45 x 45 px, where a
    quarter-voxel silhouette error is 2 px a side) >= 0.7."""
    lookup = gt_to_instance(scene, built)
    for angle in (0.3, 2.0, 4.4):  # between the fused poses
        pose = orbit_pose(angle)
        labels, depth = render_gt(scene, pose)
        mask = render_instance_mask(built, INTRINSICS, W, H, pose, depth)
        for obj, inst in lookup.items():
            gt, got = labels == obj, mask == inst
            if gt.sum() < 300:
                continue
            iou = (gt & got).sum() / (gt | got).sum()
            assert iou >= (0.8 if gt.sum() >= 2000 else 0.7), (angle, obj, iou)


def test_object_behind_unmapped_board_does_not_leak(scene: Scene, built: InstanceMap) -> None:
    hidden = gt_to_instance(scene, built)[HIDDEN]
    pose = look_at(np.array([0.38, -1.2, 0.95]), np.array([0.38, 0.0, TABLE_TOP + 0.05]))
    labels, depth = render_gt(scene, pose)
    assert (labels == HIDDEN).sum() == 0
    leaked = render_instance_mask(built, INTRINSICS, W, H, pose, None)
    assert (leaked == hidden).sum() > 300
    masked = render_instance_mask(built, INTRINSICS, W, H, pose, depth)
    assert (masked == hidden).sum() == 0


def test_same_inputs_give_same_map(frames: list[Frame], built: InstanceMap) -> None:
    again, _ = build_map(frames)
    for a, b in zip(built.instance_voxels(), again.instance_voxels(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert built.instances() == again.instances()


def test_summaries_describe_the_voxels(built: InstanceMap) -> None:
    ijk, ids = built.instance_voxels()
    for s in built.instances():
        centres = (ijk[ids == s.instance_id] + 0.5) * built.config.voxel_size
        assert s.voxel_count == len(centres)
        np.testing.assert_allclose(s.centroid, centres.mean(axis=0), atol=1e-9)
        assert np.all(np.asarray(s.bbox_min) <= centres.min(axis=0))
        assert np.all(np.asarray(s.bbox_max) >= centres.max(axis=0))
        assert s.n_observations >= built.config.min_observations
        assert s.class_name is None


def test_arrays_round_trip(built: InstanceMap) -> None:
    loaded = InstanceMap.from_arrays(built.to_arrays(), built.config)
    for got, want in zip(loaded.instance_voxels(), built.instance_voxels(), strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(loaded.instance_points(), built.instance_points(), atol=1e-6)
    assert loaded.instances() == built.instances()
    occ_got, state_got = loaded.occupancy_voxels()
    occ_want, state_want = built.occupancy_voxels()
    np.testing.assert_array_equal(occ_got, occ_want)
    np.testing.assert_array_equal(state_got, state_want)
    with pytest.raises(ValueError, match="voxel_size"):
        InstanceMap.from_arrays(built.to_arrays(), MapConfig(voxel_size=0.03))


def test_free_floor_point_near_each_instance(built: InstanceMap) -> None:
    ijk, state = built.occupancy_voxels()
    assert set(np.unique(state).tolist()) == {1, 2}
    occupied = {tuple(v) for v in ijk[state == 1].tolist()}
    assert not any(tuple(v) in occupied for v in ijk[state == 2].tolist())
    assert abs(built.floor_z()) <= built.config.occupancy_voxel
    grid = built.floor_grid()
    for s in built.instances():
        goal = grid.free_point_near((s.centroid[0], s.centroid[1]), max_dist=1.0)
        assert goal is not None
        assert np.hypot(goal[0] - s.centroid[0], goal[1] - s.centroid[1]) <= 1.0
        # not under the table (0.6 x 0.4 half extents) and on the floor
        assert abs(goal[0]) > 0.6 or abs(goal[1]) > 0.4
        assert goal[2] == pytest.approx(built.floor_z())


def ring_around_object_5(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.bool_]:
    """The table top within 3 cm of object 5's footprint (0.16 x 0.1 m centred on (0, -0.1))."""
    dx, dy = np.abs(x), np.abs(y + 0.1)
    return (dx < 0.11) & (dy < 0.08) & ((dx > 0.08) | (dy > 0.05))


def test_a_flush_piece_touching_an_object_is_dropped_not_joined(
    scene: Scene, frames: list[Frame]
) -> None:
    # A segmentation that cuts the table top round an object's foot into one more segment in
    # every frame: the piece touches the object all round, but is flush with the table.
    m = InstanceMap(MapConfig())
    rng = np.random.default_rng(0)
    for labels, depth, pose in frames:
        ring = with_table_segment(corrupt(labels, rng), depth, pose, ring_around_object_5)
        m.integrate(ring, depth, INTRINSICS, pose)
    m.finalize()
    ijk, ids = m.instance_voxels()
    gt_ijk, gt_ids = gt_voxels(scene, m.config.voxel_size)
    result = match_instances(ijk, ids, gt_ijk, gt_ids, m.config.voxel_size)
    assert result["precision"] == 1.0 and result["recall"] == 1.0
    inst = gt_to_instance(scene, m)[5]
    centres = (ijk[ids == inst] + 0.5) * m.config.voxel_size
    beyond_foot = (np.abs(centres[:, 0]) > 0.1) | (np.abs(centres[:, 1] + 0.1) > 0.07)
    on_ring = beyond_foot & (centres[:, 2] < TABLE_TOP + 0.02)
    assert not on_ring.any(), f"{int(on_ring.sum())} voxels of the table ring joined object 5"


def test_voxel_keys_round_trip() -> None:
    ijk = np.array([[0, 0, 0], [-1, 2, -3], [131071, -131072, 5]], dtype=np.int32)
    np.testing.assert_array_equal(unpack(pack(ijk)), ijk)
    with pytest.raises(ValueError):
        pack(np.array([[131072, 0, 0]], dtype=np.int32))


def cut_head(labels: NDArray[np.int32], depth: NDArray[np.float32], pose: NDArray[np.float64],
             obj: int, height: float, head_id: int) -> NDArray[np.int32]:
    """Labels with object ``obj``'s pixels above world height ``height`` given ``head_id``."""
    fx, fy, cx, cy = INTRINSICS
    vv, uu = np.nonzero(labels == obj)
    d = depth[vv, uu]
    cam = np.stack([(uu - cx) / fx * d, (vv - cy) / fy * d, d], axis=1)
    z = cam @ pose[2, :3] + pose[2, 3]
    out = labels.copy()
    out[vv[z > height], uu[z > height]] = head_id
    return out


@pytest.mark.parametrize("join", [True, False])
def test_an_object_cut_at_the_same_height_in_every_frame_is_one_instance(
    scene: Scene, frames: list[Frame], join: bool
) -> None:
    # Object 3 (0.22 m tall) loses its top 6 cm to a second segment in every frame, as a doll's
    # head does at the depth step under its chin: only joining touching instances mends it.
    config = MapConfig() if join else MapConfig(merge_touching_contact=None)
    m = InstanceMap(config)
    for labels, depth, pose in frames:
        m.integrate(cut_head(labels, depth, pose, 3, TABLE_TOP + 0.16, 9), depth, INTRINSICS, pose)
    m.finalize()
    ijk, ids = m.instance_voxels()
    gt_ijk, gt_ids = gt_voxels(scene, m.config.voxel_size)
    result = match_instances(ijk, ids, gt_ijk, gt_ids, m.config.voxel_size)
    assert result["recall"] == 1.0
    assert len(np.unique(ids)) == len(scene.object_points) + (0 if join else 1)
    assert result["precision"] == (1.0 if join else len(scene.object_points) / 7)


def test_voxel_lookup_finds_each_key_or_minus_one() -> None:
    rng = np.random.default_rng(3)
    table = np.unique(rng.integers(-(1 << 40), 1 << 40, 5000))
    position = {int(k): i for i, k in enumerate(table)}
    for n in (10, 50_000):  # searched as given, and sorted first
        queries = np.concatenate([rng.choice(table, n), rng.integers(-(1 << 40), 1 << 40, n)])
        expected = np.array([position.get(int(k), -1) for k in queries])
        np.testing.assert_array_equal(lookup(table, queries), expected)
        ascending = np.sort(queries)
        np.testing.assert_array_equal(
            lookup(table, ascending, ascending=True), expected[np.argsort(queries, kind="stable")]
        )
    assert (lookup(table[:0], table) == -1).all()


def test_building_from_tables_equals_integrating_frame_by_frame(frames: list[Frame]) -> None:
    """build_map observes frames ahead in threads; the map must be the one integrate builds."""
    rng = np.random.default_rng(5)
    depth_mm = [np.round(depth * 1000).astype(np.uint16) for _, depth, _ in frames]
    segments = [corrupt(labels, rng) for labels, _, _ in frames]
    n = len(frames)
    frames_table = pa.table({
        "frame_idx": pa.array(range(n), pa.int32()),
        "stamp_ns": pa.array([k * 100_000_000 for k in range(n)], pa.int64()),
        "width": [W] * n, "height": [H] * n,
        "fx": [INTRINSICS[0]] * n, "fy": [INTRINSICS[1]] * n,
        "cx": [INTRINSICS[2]] * n, "cy": [INTRINSICS[3]] * n,
        "rgb": [b""] * n,
        "depth_mm": [encode_depth_mm(d) for d in depth_mm],
    })
    pose7 = np.array([matrix_to_pose7(pose) for _, _, pose in frames])
    poses = pa.table(
        {"frame_idx": pa.array(range(n), pa.int32())}
        | {k: pose7[:, i] for i, k in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw"))}
    )
    labels = pa.table({
        "frame_idx": pa.array(range(n), pa.int32()),
        "labels_png": [labels_to_png(s) for s in segments],
    })
    threaded = build_map_from_logs([LogForMap("log", frames_table, poses, labels)], MapConfig())

    serial = InstanceMap(MapConfig())
    pose_of = poses_by_frame(poses)
    for k, (seg, mm) in enumerate(zip(segments, depth_mm, strict=True)):
        serial.integrate(seg, mm.astype(np.float32) * np.float32(1e-3), INTRINSICS, pose_of[k])
    serial.finalize()

    ours, theirs = threaded.to_arrays(), serial.to_arrays()
    assert ours.keys() == theirs.keys()
    for name in ours:
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)
    assert threaded.instances() == serial.instances()
    assert len(threaded.instances()) >= 4


def cut_at_right(
    labels: NDArray[np.int32], depth: NDArray[np.float32], obj: int
) -> tuple[NDArray[np.int32], NDArray[np.float32], tuple[float, float, float, float]]:
    """The frame cropped so that its right edge runs through the middle of object ``obj``, as
    the image cuts short a furniture edge it shows; intrinsics move with the crop."""
    cols = np.nonzero((labels == obj).any(axis=0))[0]
    right = int(cols[len(cols) // 2])
    left = max(0, right - 320)
    fx, fy, cx, cy = INTRINSICS
    return labels[:, left:right], depth[:, left:right], (fx, fy, cx - left, cy)


@pytest.mark.parametrize("rule", [None, 1])
def test_an_instance_only_ever_cut_short_is_dropped(
    scene: Scene, frames: list[Frame], rule: int | None
) -> None:
    # Object 3 always runs out of the right edge of the image; the other objects are seen
    # whole in some frames. Segments are the true masks: a segmentation that split object 3
    # would show its left piece whole.
    m = InstanceMap(MapConfig(min_whole_views=rule))
    whole_views = dict.fromkeys(scene.object_points, 0)
    g = OUTLINE_GAP_PX
    for labels, depth, pose in frames:
        if not (labels == 3).any():
            continue
        crop_labels, crop_depth, intrinsics = cut_at_right(labels, depth, 3)
        for obj in whole_views:
            region = crop_labels == obj
            clear = not (region[:, :g].any() or region[:, -g:].any())
            whole_views[obj] += int(region.sum() > m.config.min_segment_px and clear)
        m.integrate(crop_labels, crop_depth, intrinsics, pose)
    m.finalize()
    kept = set(gt_to_instance(scene, m))
    seen_whole = {obj for obj, n in whole_views.items() if n >= m.config.min_observations}
    assert whole_views[3] == 0
    assert seen_whole == set(scene.object_points) - {3}
    if rule is None:
        assert kept == set(scene.object_points)
    else:
        assert kept == seen_whole
