"""Instance ids that hold across map versions: the matcher on voxel sets, then two nights of a
rendered table-top scene through the real map task (an object removed, one moved, one added,
another trajectory), a changed map parameter, and manual photo links following their objects."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pytest
from numpy.typing import NDArray
from test_mapping import (
    INTRINSICS,
    TABLE_TOP,
    Scene,
    _box,
    _cylinder,
    _on_table,
    corrupt,
    gt_voxels,
    orbit_pose,
    render_gt,
    sample_surface,
)

from tasks.frame_codec import Frame, encode_depth_mm, encode_rgb_png
from tasks.logs.manifest import LogEntry
from tasks.mapping.appearance import instance_histograms
from tasks.mapping.evaluate import match_instances as match_to_truth
from tasks.mapping.identity import MapInstances, match_instances, overlap_ious
from tasks.mapping.task import map_task
from tasks.o3d import o3d
from tasks.photos.carry import carried_manual_links
from tasks.photos.link_task import previous_manual_links
from tasks.photos.links import Link, links_table
from tasks.transforms import matrix_to_pose7
from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.store import read_partition, read_table, write_partition

VS = 0.02
RED = np.array([0.9, 0.1, 0.0, 0.0], np.float32)
BLUE = np.array([0.0, 0.1, 0.0, 0.9], np.float32)


def shell(lo: tuple[int, int, int], size: tuple[int, int, int]) -> NDArray[np.int32]:
    """Voxel indices of a box's surface (what a map keeps of an object)."""
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in size], indexing="ij"), -1).reshape(-1, 3)
    edge = ((grid == 0) | (grid == np.array(size) - 1)).any(axis=1)
    return (grid[edge] + np.array(lo)).astype(np.int32)


def shifted(voxels: NDArray[np.int32], by: tuple[int, int, int]) -> NDArray[np.int32]:
    return voxels + np.array(by, np.int32)


def instances(
    objects: dict[int, NDArray[np.int32]],
    hists: dict[int, NDArray[np.float32]] | None = None,
    voxel_size: float = VS,
) -> MapInstances:
    ijk = np.concatenate(list(objects.values()))
    ids = np.concatenate([np.full(len(v), i, np.int32) for i, v in objects.items()])
    centroids = {
        i: tuple(float(c) for c in (v.mean(axis=0) + 0.5) * voxel_size) for i, v in objects.items()
    }
    return MapInstances(voxel_size, ijk, ids, centroids, hists or {})  # type: ignore[arg-type]


def test_shifted_and_changed_objects_keep_ids_removed_are_gone_added_are_new() -> None:
    mug, box = shell((0, 0, 0), (5, 5, 6)), shell((20, 0, 0), (8, 6, 4))
    previous = instances({3: mug, 7: box, 9: shell((0, 30, 0), (4, 4, 9))})
    rng = np.random.default_rng(0)
    worn = box[rng.random(len(box)) > 0.2]  # a fifth of its surface no longer seen
    new = instances({1: worn, 2: shifted(mug, (2, 1, 0)), 3: shell((40, 40, 0), (5, 5, 5))})

    out = match_instances(previous, new, max_used_id=12)

    assert out.stable_ids == {1: 7, 2: 3, 3: 13}
    assert out.gone == [9]
    assert out.counts() == {"matched": 2, "new": 1, "gone": 1}
    by_id = {m.instance_id: m for m in out.matches if m.instance_id is not None}
    assert by_id[3].status == "matched" and by_id[3].overlap_iou is not None
    assert 0.3 < by_id[3].overlap_iou < 1.0  # 4 cm off: overlaps, not identical
    assert by_id[13].status == "new" and by_id[13].previous_id is None
    assert [m.instance_id for m in out.matches] == [3, 7, 13, None]


def test_first_map_numbers_above_the_ids_used_before() -> None:
    new = instances({1: shell((0, 0, 0), (4, 4, 4)), 2: shell((10, 0, 0), (4, 4, 4))})
    out = match_instances(None, new, max_used_id=0)
    assert out.stable_ids == {1: 1, 2: 2} and out.counts() == {"matched": 0, "new": 2, "gone": 0}
    assert match_instances(None, new, max_used_id=40).stable_ids == {1: 41, 2: 42}


def test_appearance_breaks_a_tie_between_two_overlapping_candidates() -> None:
    wide = shell((0, 0, 0), (12, 4, 4))
    left, right = wide[wide[:, 0] < 6], wide[wide[:, 0] >= 6]
    previous = instances({5: wide}, {5: RED})
    for red_half, expected in ((2, {1: 6, 2: 5}), (1, {1: 5, 2: 6})):
        hists = {red_half: RED, 3 - red_half: BLUE}
        new = instances({1: left, 2: right}, hists)
        pair_new, _, iou = overlap_ious(previous, new, 0.04)
        assert abs(iou[pair_new == 1][0] - iou[pair_new == 2][0]) < 1e-9  # an exact tie
        out = match_instances(previous, new, max_used_id=5)
        assert out.stable_ids == expected
        matched = next(m for m in out.matches if m.status == "matched")
        assert matched.appearance == pytest.approx(1.0)


def test_a_moved_object_is_recognised_by_colour_within_the_distance_gate() -> None:
    cube = shell((0, 0, 0), (5, 5, 5))
    previous = instances({4: cube, 8: shifted(cube, (0, 20, 0))}, {4: RED, 8: BLUE})
    new = instances(
        {1: shifted(cube, (15, 0, 0)), 2: shifted(cube, (0, 120, 0))},  # 30 cm away; 2 m away
        {1: RED, 2: BLUE},
    )
    out = match_instances(previous, new, max_used_id=8)
    assert out.stable_ids == {1: 4, 2: 9}
    moved = next(m for m in out.matches if m.instance_id == 4)
    assert moved.overlap_iou == 0.0 and moved.appearance == pytest.approx(1.0)
    assert out.gone == [8]
    alone = instances({4: cube}, {4: RED})
    unlike = instances({1: shifted(cube, (15, 0, 0))}, {1: BLUE})
    assert match_instances(alone, unlike, 4).stable_ids == {1: 5}
    larger = instances({1: shell((15, 0, 0), (9, 9, 9))}, {1: RED})  # same colour, 3x the voxels
    assert match_instances(alone, larger, 4).stable_ids == {1: 5}


def test_voxel_sets_of_different_voxel_sizes_are_compared_on_one_grid() -> None:
    fine = shell((0, 0, 0), (12, 9, 6))  # 24 x 18 x 12 cm at 2 cm
    coarse = shell((0, 0, 0), (8, 6, 4))  # the same box at 3 cm
    out = match_instances(instances({2: fine}), instances({1: coarse}, voxel_size=0.03), 2)
    assert out.stable_ids == {1: 2}


def test_colour_histograms_count_only_pixels_that_show_the_instance() -> None:
    rgb = np.zeros((40, 60, 3), np.uint8)
    rgb[:, :30] = (250, 10, 10)
    rgb[:, 30:] = (10, 10, 250)
    depth = np.full((40, 60), 2.0, np.float32)  # a wall 2 m ahead, left half red, right blue
    frame = Frame(0, 0, rgb, depth, (50.0, 50.0, 29.5, 19.5), np.eye(4))
    ys, xs = np.meshgrid(np.linspace(-0.3, 0.3, 5), np.linspace(-1.0, -0.2, 5))
    on_wall = np.column_stack([xs.ravel(), ys.ravel(), np.full(25, 2.0)])
    hidden = on_wall * [1.0, 1.0, 1.5]  # 3 m ahead: behind the wall
    points = np.concatenate([on_wall, hidden])
    ids = np.repeat(np.array([4, 9], np.int32), 25)
    hists = instance_histograms(points, ids, [frame, frame])
    assert sorted(hists) == [4]  # the hidden instance was never seen
    red = (3 * 4 + 0) * 4 + 0  # 4 bins a channel: r=3, g=0, b=0
    assert hists[4][red] == pytest.approx(1.0)


def test_manual_links_follow_matched_instances_and_drop_gone_ones() -> None:
    links = links_table(
        [
            Link("mug", 3, None, "manual"),
            Link("lamp", 9, None, "manual"),
            Link("book", 7, 0.4, "retrieval"),
        ],
        "home",
        "map-old",
        "fp",
    )
    matches = pa.table(
        {
            "status": ["matched", "matched", "gone"],
            "instance_id": pa.array([3, 7, None], pa.int32()),
            "previous_instance_id": pa.array([3, 7, 9], pa.int32()),
        }
    )
    assert carried_manual_links(links, matches) == [Link("mug", 3, None, "manual")]


# -- two nights through the map task ------------------------------------------------------------

COLOURS = {
    1: (200, 40, 40),
    2: (40, 200, 40),
    3: (40, 40, 200),
    4: (220, 200, 30),
    5: (200, 40, 200),
    6: (30, 200, 220),
    7: (250, 140, 20),
}
ENV = "home"


def scene_of(objects: dict[int, o3d.geometry.TriangleMesh]) -> Scene:
    raycaster = o3d.t.geometry.RaycastingScene()
    labels = []
    floor = _box((4.0, 4.0, 0.02), (0.0, 0.0, -0.01))
    for mesh in (floor, _box((1.2, 0.8, 0.04), (0.0, 0.0, TABLE_TOP - 0.02))):
        raycaster.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        labels.append(0)
    points = {}
    for obj, mesh in objects.items():
        raycaster.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        labels.append(obj)
        pts = sample_surface(mesh, 20000, np.random.default_rng(obj))
        points[obj] = pts[pts[:, 2] > TABLE_TOP + 0.003]
    return Scene(raycaster, np.asarray(labels, dtype=np.int32), points)


def night_one() -> Scene:
    return scene_of(
        {
            1: _on_table((0.12, 0.08, 0.16), -0.35, 0.15),
            2: _cylinder(0.04, 0.12, -0.1, 0.2),
            3: _on_table((0.06, 0.06, 0.22), 0.15, 0.18),
            4: _cylinder(0.05, 0.09, -0.25, -0.2),
            5: _on_table((0.16, 0.1, 0.05), 0.0, -0.1),
            6: _on_table((0.07, 0.07, 0.1), 0.38, -0.05),
        }
    )


def night_two() -> Scene:
    """Object 2 taken away, 1 moved 32 cm, 5 nudged 3 cm, 7 put down."""
    return scene_of(
        {
            1: _on_table((0.12, 0.08, 0.16), -0.45, -0.15),
            3: _on_table((0.06, 0.06, 0.22), 0.15, 0.18),
            4: _cylinder(0.05, 0.09, -0.25, -0.2),
            5: _on_table((0.16, 0.1, 0.05), 0.03, -0.1),
            6: _on_table((0.07, 0.07, 0.1), 0.38, -0.05),
            7: _cylinder(0.04, 0.1, 0.4, 0.22),
        }
    )


def write_log(
    root: Path, scene: Scene, log_id: str, angles: NDArray[np.float64], seed: int
) -> None:
    """frames, poses and segments tables of a robot orbiting the table (segments corrupted)."""
    rng = np.random.default_rng(seed)
    lut = np.full((8, 3), 120, np.uint8)
    for obj, rgb in COLOURS.items():
        lut[obj] = rgb
    frames: dict[str, list[object]] = {k: [] for k in ("rgb", "depth_mm", "odom_pose", "labels")}
    poses = []
    for angle in angles:
        pose = orbit_pose(float(angle))
        labels, depth = render_gt(scene, pose)
        frames["rgb"].append(encode_rgb_png(lut[labels]))
        frames["depth_mm"].append(encode_depth_mm(np.round(depth * 1000).astype(np.uint16)))
        frames["labels"].append(
            cv2.imencode(".png", corrupt(labels, rng).astype(np.uint16))[1].tobytes()
        )
        poses.append(matrix_to_pose7(pose))
    n = len(angles)
    keys = {"robot_id": ["r1"] * n, "env_id": [ENV] * n, "log_id": [log_id] * n}
    idx, stamps = list(range(n)), [i * 100_000_000 for i in range(n)]
    fx, fy, cx, cy = INTRINSICS
    h, w = 480, 640
    write_partition(
        root,
        "frames",
        pa.table(
            {
                **keys,
                "frame_idx": idx,
                "stamp_ns": stamps,
                "camera_frame": ["camera"] * n,
                "width": [w] * n,
                "height": [h] * n,
                "fx": [fx] * n,
                "fy": [fy] * n,
                "cx": [cx] * n,
                "cy": [cy] * n,
                "rgb_format": ["png"] * n,
                "rgb": frames["rgb"],
                "depth_stamp_ns": stamps,
                "depth_mm": frames["depth_mm"],
                "odom_pose": [list(p) for p in poses],
                "odom_source": ["dataset"] * n,
                "blur_score": [500.0] * n,
                "fingerprint": [log_id] * n,
            }
        ),
        log_id,
    )
    p7 = np.array(poses)
    write_partition(
        root,
        "poses",
        pa.table(
            {
                **keys,
                "frame_idx": idx,
                "stamp_ns": stamps,
                **{c: p7[:, i] for i, c in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw"))},
                "source": ["dataset"] * n,
                "fingerprint": [log_id] * n,
            }
        ),
        log_id,
    )
    write_partition(
        root,
        "segments",
        pa.table(
            {
                **keys,
                "deblur": ["none"] * n,
                "frame_idx": idx,
                "n_segments": [12] * n,
                "labels_png": frames["labels"],
                "fingerprint": [log_id] * n,
            }
        ),
        log_id,
    )


def build(root: Path, log_id: str, params: dict[str, object] | None = None) -> dict[str, object]:
    entry = LogEntry(root / f"{log_id}.bag", "r1", ENV, log_id)
    return map_task.fn(root, ENV, [entry], {log_id: log_id}, "none", params or {}, False, False)


def object_ids(root: Path, scene: Scene, map_version: str) -> dict[int, int]:
    """Scene object -> its instance id in a map version (by voxel overlap with the truth)."""
    voxels = read_partition(root, "voxels", {"env_id": ENV, "map_version": map_version})
    inst = voxels.filter(pa.compute.equal(voxels["layer"], "instance"))
    ijk = np.stack([inst[c].to_numpy() for c in ("ix", "iy", "iz")], axis=1)
    gt_ijk, gt_ids = gt_voxels(scene, VS)
    found = match_to_truth(ijk, inst["instance_id"].to_numpy(), gt_ijk, gt_ids, VS)
    assert found["recall"] == 1.0 and found["precision"] == 1.0, found
    return {int(g): int(m) for m, g, _ in found["matches"]}


@pytest.mark.slow
def test_a_rebuilt_map_keeps_the_ids_of_last_nights_objects(tmp_path: Path) -> None:
    one, two = night_one(), night_two()
    write_log(tmp_path, one, "night1", np.linspace(0, 2 * np.pi, 16, endpoint=False), seed=1)
    # tonight the robot starts elsewhere and turns the other way: objects are met in another order
    write_log(tmp_path, two, "night2", 2.5 - np.linspace(0, 2 * np.pi, 16, endpoint=False), seed=2)

    first = build(tmp_path, "night1")
    v1 = str(first["map_version"])
    ids1 = object_ids(tmp_path, one, v1)
    assert sorted(ids1.values()) == [1, 2, 3, 4, 5, 6]
    assert first["previous_map_version"] is None and first["new"] == 6

    second = build(tmp_path, "night2")
    v2 = str(second["map_version"])
    ids2 = object_ids(tmp_path, two, v2)
    assert second["previous_map_version"] == v1
    assert {o: ids2[o] for o in (1, 3, 4, 5, 6)} == {o: ids1[o] for o in (1, 3, 4, 5, 6)}
    assert ids2[7] == 7  # above every id used before
    assert (second["matched"], second["new"], second["gone"]) == (5, 1, 1)

    refresh_catalog(tmp_path)
    con = connect(tmp_path)
    try:
        rows = con.execute(
            "SELECT status, instance_id, previous_instance_id, overlap_iou, appearance_score "
            "FROM instance_matches WHERE map_version = ? ORDER BY status, instance_id",
            [v2],
        ).fetchall()
    finally:
        con.close()
    assert [r[:3] for r in rows if r[0] == "gone"] == [("gone", None, ids1[2])]
    moved = next(r for r in rows if r[1] == ids1[1])
    assert moved[0] == "matched" and moved[3] < 0.2 and moved[4] > 0.7  # by colour, not overlap
    nudged = next(r for r in rows if r[1] == ids1[5])
    assert nudged[3] > 0.3

    # the same build again recomputes nothing; a changed parameter is a new version of the same ids
    again = build(tmp_path, "night2")
    same = ("fingerprint", "map_version", "previous_map_version", "matched", "new", "gone")
    assert again["cached"] and {k: again[k] for k in same} == {k: second[k] for k in same}
    third = build(tmp_path, "night2", {"min_observations": 2})
    assert third["map_version"] not in (v1, v2) and third["previous_map_version"] == v2
    assert object_ids(tmp_path, two, str(third["map_version"])) == ids2
    assert (third["matched"], third["new"], third["gone"]) == (6, 0, 0)

    # a manual link made on last night's map follows the mug to tonight's; the gone one drops
    write_partition(
        tmp_path,
        "photo_links",
        links_table(
            [Link("mug", ids1[1], None, "manual"), Link("cup", ids1[2], None, "manual")],
            ENV,
            v1,
            "links-fp",
        ),
        "links-fp",
    )
    assert previous_manual_links(tmp_path, ENV, v2) == [Link("mug", ids1[1], None, "manual")]
    stamps = read_table(tmp_path, "stage_runs", filters=[("stage", "=", "map")])
    assert sorted(stamps["status"].to_pylist()) == ["cached", "done", "done", "done"]
