"""The demo world, small variant: files, logs, ground truth and photos, rendered for real."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from PIL import Image, ImageOps
from rosbags.highlevel import AnyReader

from flows.demo import demo_env_id
from tasks.crops.boxes import boxes_from_mask
from tasks.logs.typestores import typestore_for
from tasks.world.config import EPOCH_NS, CameraEffects
from tasks.world.generate import WorldSummary, generate_world, is_current_world
from tasks.world.object_shapes import CLASSES
from tasks.world.placement import WorldObject, choose_targets

SEED = 3


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> WorldSummary:
    out = tmp_path_factory.mktemp("world") / "w"
    return generate_world(out, seed=SEED, small=True, formats=("ros1", "mcap"), progress=False)


def _doc(s: WorldSummary) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((s.out_dir / "world.json").read_text())
    return doc


def test_same_seed_gives_same_bytes(world: WorldSummary, tmp_path: Path) -> None:
    again = generate_world(
        tmp_path / "w", seed=SEED, small=True, formats=("ros1", "mcap"), progress=False
    )
    assert again.files == world.files
    assert (again.out_dir / "world.json").read_bytes() == (
        world.out_dir / "world.json"
    ).read_bytes()
    for rel, digest in world.files.items():  # the recorded hashes are those of the files
        assert hashlib.sha256((world.out_dir / rel).read_bytes()).hexdigest() == digest


def test_a_world_made_under_other_settings_is_stale(world: WorldSummary) -> None:
    doc = _doc(world)
    assert is_current_world(doc, SEED, small=True)
    assert not is_current_world(doc, SEED + 1, small=True)
    assert not is_current_world(doc, SEED, small=False)
    older = {**doc, "config": {k: v for k, v in doc["config"].items() if k != "n_targets"}}
    assert not is_current_world(older, SEED, small=True)
    assert not is_current_world({**doc, "effects": {**doc["effects"], "jpeg": False}}, SEED, True)


def test_logs_match_summary(world: WorldSummary) -> None:
    doc = _doc(world)
    assert doc["counts"]["frames"] == 40 and doc["counts"]["targets"] == 3
    for fmt, path in world.logs.items():
        with AnyReader([path], default_typestore=typestore_for(fmt == "ros1")) as reader:
            counts: dict[str, int] = {}
            stamps: dict[str, list[int]] = {}
            for conn, _, raw in reader.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
                msg = reader.deserialize(raw, conn.msgtype)
                header = msg.transforms[0].header if conn.topic.startswith("/tf") else msg.header
                stamps.setdefault(conn.topic, []).append(
                    header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
                )
            assert counts == world.topics
            cam = stamps["/camera/color/image_raw/compressed"]
            assert cam[0] == EPOCH_NS and cam == sorted(cam)
            assert cam == stamps["/camera/depth/image_raw"]
            types = {c.topic: c.msgtype for c in reader.connections}
            assert types["/lidar/points"] == "sensor_msgs/msg/PointCloud2"
            assert types["/odom"] == "nav_msgs/msg/Odometry"
            assert types["/tf_static"] == "tf2_msgs/msg/TFMessage"


def test_targets_have_masks_and_photos(world: WorldSummary) -> None:
    root = world.out_dir
    objects = json.loads((root / "gt/objects.json").read_text())
    targets = [o for o in objects if o["is_target"]]
    assert len(targets) == 3 and len(objects) == world.n_objects
    masks = [
        cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((root / "gt/masks").glob("*.png"))
    ]
    assert len(masks) == 40 and masks[0].dtype == np.uint16
    boxed = [{b.instance_id for b in boxes_from_mask(m)} for m in masks]
    for t in targets:
        frames_with = sum(int((m == t["id"] + 1).any()) for m in masks)
        assert frames_with >= 1, t["name"]
        assert sum(t["id"] + 1 in ids for ids in boxed) >= 1, t["name"]  # so it can have crops
        assert world.visibility[t["name"]]["frames_visible"] == frames_with
        assert len(list((root / "photos/query" / t["name"]).glob("*.jpg"))) == 4
        assert len(list((root / "photos/train" / t["name"]).glob("*.jpg"))) == 1
        assert (root / t["mesh"]).stat().st_size > 0 and (root / t["points"]).stat().st_size > 0


def test_photo_exif_and_size(world: WorldSummary) -> None:
    records = json.loads((world.out_dir / "gt/photos.json").read_text())
    assert {r["exif_orientation"] for r in records} == {1, 6}
    for r in records:
        with Image.open(world.out_dir / r["file"]) as im:
            assert im.getexif().get(0x0112) == r["exif_orientation"]
            assert max(im.size) >= 1280
            upright = ImageOps.exif_transpose(im)
            assert list(upright.size) == r["upright_size"]


def test_odometry_and_effects_switch_off(tmp_path: Path) -> None:
    off = CameraEffects(
        motion_blur=False,
        sensor_noise=False,
        exposure_error=False,
        jpeg=False,
        depth_noise=False,
        depth_holes=False,
    )
    s = generate_world(
        tmp_path / "w", seed=1, small=True, odometry=False, effects=off, progress=False
    )
    assert "/odom" not in s.topics and "/tf" not in s.topics
    assert s.topics["/tf_static"] == 1 and s.topics["/camera/color/image_raw"] == 40
    with AnyReader([s.logs["ros1"]], default_typestore=typestore_for(True)) as reader:
        conn = next(c for c in reader.connections if c.topic == "/camera/depth/image_raw")
        _, _, raw = next(reader.messages(connections=[conn]))
        depth = np.frombuffer(reader.deserialize(raw, conn.msgtype).data, "<u2")
    # without noise every depth in range is an exact render; some pixels are still out of range
    assert depth.max() <= 4500 and (depth > 0).mean() > 0.5


def _gt_camera_stamps(world_dir: Path) -> list[int]:
    lines = (world_dir / "gt" / "camera_poses.csv").read_text().splitlines()[1:]
    return [int(line.split(",")[1]) for line in lines]


def test_ingest_reads_every_frame_of_each_log_format(world: WorldSummary) -> None:
    from tasks.ingest import IngestOptions, LogMeta, ingest_log

    stamps = _gt_camera_stamps(world.out_dir)
    for fmt, path in world.logs.items():
        result = ingest_log(path, LogMeta("r", "e", fmt), IngestOptions(), "fp")
        assert result.frames.column("stamp_ns").to_pylist() == stamps, fmt
        assert result.report.n_scans == world.topics["/lidar/points"]
        assert result.frames.column("odom_source").null_count == 0


def test_without_odometry_kiss_icp_on_the_lidar_tracks_the_camera(tmp_path: Path) -> None:
    from tasks.ingest import IngestOptions, LogMeta, ingest_log
    from tasks.poses import PoseConfig, estimate_poses, trajectory_matrices
    from tasks.transforms import ate_rmse

    s = generate_world(tmp_path / "w", seed=SEED, small=True, odometry=False, progress=False)
    ingested = ingest_log(s.logs["ros1"], LogMeta("r", "e", "l"), IngestOptions(), "fp")
    assert ingested.frames.column("stamp_ns").to_pylist() == _gt_camera_stamps(s.out_dir)
    assert ingested.frames.column("odom_pose").null_count == ingested.frames.num_rows
    poses, report = estimate_poses(ingested.frames, ingested.scans, PoseConfig(), "fp")
    assert report.method == "kiss_icp_lidar" and report.n_failed_steps == 0
    rows = (s.out_dir / "gt" / "camera_poses.csv").read_text().splitlines()[1:]
    reference = np.array([[float(v) for v in r.split(",")[2:]] for r in rows]).reshape(-1, 4, 4)
    assert ate_rmse(trajectory_matrices(poses), reference) < 0.05


def test_targets_are_drawn_only_among_objects_shown_at_crop_size() -> None:
    rng = np.random.default_rng(0)
    objects: list[WorldObject] = []
    views: list[int] = []
    for cls in CLASSES:
        for k in range(6):
            i = len(objects)
            mesh: Any = None  # choose_targets reads names, classes and counts only
            objects.append(WorldObject(i, f"{cls}_{i}", cls, "procedural", cls, mesh,
                                       np.zeros((1, 1, 3), np.uint8), np.eye(4), "table"))
            # every cup is shown at crop size in 4 frames: one short of the minimum
            views.append(4 if cls == "cup" else int(rng.integers(0, 30)) if k else 5)
    crop_views = np.array(views, np.int64)
    choose_targets(objects, crop_views, 12, 5, np.random.default_rng(1))
    chosen = [o for o in objects if o.is_target]
    assert len(chosen) == 12
    assert all(crop_views[o.id] >= 5 for o in chosen)
    assert {o.cls for o in chosen} == set(CLASSES) - {"cup"}



def test_each_generated_world_gets_its_own_environment(tmp_path: Path) -> None:
    def world(where: str, doc: dict[str, object]) -> Path:
        folder = tmp_path / where
        folder.mkdir(parents=True)
        (folder / "world.json").write_text(json.dumps(doc))
        return folder

    seed0 = world("world-seed0", {"seed": 0})
    same = world("copy/world-seed0", {"seed": 0})
    regenerated = world("later/world-seed0", {"seed": 0, "config": {"n_targets": 21}})
    seed1 = world("world-seed1", {"seed": 1})
    assert demo_env_id(seed0) == demo_env_id(same)
    assert demo_env_id(seed0).startswith("demo-seed0-")
    assert demo_env_id(seed1).startswith("demo-seed1-")
    assert len({demo_env_id(seed0), demo_env_id(regenerated), demo_env_id(seed1)}) == 3
