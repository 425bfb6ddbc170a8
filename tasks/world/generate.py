"""Generate the demo world: a recorded robot exploration log, phone photos and ground truth.

Layout of DIR:
    log.bag / log_mcap/ / log_ros2/   the robot's recording, one per requested format
    photos/train/<object>/NN.jpg      5 phone photos per target in other settings
    photos/query/<object>/NN.jpg      32 phone photos per target in its map place
    gt/                               ground truth (see tasks.world.ground_truth)
    contact_sheet.jpg                 robot views beside phone photos of the same targets
    world.json                        seed, config, counts, topics, visibility, file hashes
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from tasks.logs.writer import LogWriter
from tasks.world.assets import load_assets
from tasks.world.camera_effects import decode_jpeg, exposure_sequence
from tasks.world.config import EPOCH_NS, CameraEffects, WorldConfig
from tasks.world.contact_sheet import make_contact_sheet
from tasks.world.ground_truth import (
    MASK_OFFSET,
    object_record,
    visibility_stats,
    write_objects,
    write_pose_csv,
)
from tasks.world.lidar import beam_directions, scan
from tasks.world.odometry import wheel_odometry
from tasks.world.phone import phone_intrinsics
from tasks.world.placement import choose_targets
from tasks.world.robot_camera import RobotCamera, base_t_camera, base_t_lidar
from tasks.world.scene import World, build_world
from tasks.world.trajectory import Trajectory, exploration_trajectory
from tasks.world.workers import Context, FrameResult, PhotoResult, RenderPool

F64 = NDArray[np.float64]

LOG_PATHS = {"ros1": "log.bag", "mcap": "log_mcap", "ros2": "log_ros2"}
FRAMES = {
    "odom": "odom",
    "base": "base_link",
    "camera": "camera_color_optical_frame",
    "lidar": "lidar",
}
TOPICS = {
    "image": "/camera/color/image_raw",
    "image_compressed": "/camera/color/image_raw/compressed",
    "camera_info": "/camera/color/camera_info",
    "depth": "/camera/depth/image_raw",
    "odom": "/odom",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "lidar": "/lidar/points",
}


@dataclass
class WorldSummary:
    out_dir: Path
    seed: int
    small: bool
    n_objects: int
    targets: list[str]
    n_frames: int
    n_scans: int
    n_odom: int
    n_train_photos: int
    n_query_photos: int
    logs: dict[str, Path]
    topics: dict[str, int]  # topic -> message count
    visibility: dict[str, dict[str, int | float]]
    elapsed_s: float
    files: dict[str, str] = field(default_factory=dict)  # relative path -> sha256


def _stamps(n: int, hz: float) -> list[int]:
    return [EPOCH_NS + round(i * 1e9 / hz) for i in range(n)]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _file_hashes(root: Path) -> dict[str, str]:
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.name != "world.json")
    return {p.relative_to(root).as_posix(): _sha256(p) for p in files}


class _Recorder:
    """Writes every message to every requested log format and counts them per topic."""

    def __init__(self, stack: ExitStack, out_dir: Path, formats: tuple[str, ...]) -> None:
        self.writers = [
            stack.enter_context(LogWriter(out_dir / LOG_PATHS[f], f))  # type: ignore[arg-type]
            for f in formats
        ]
        self.counts: dict[str, int] = {}

    def count(self, topic: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def frame(self, cfg: WorldConfig, stamp: int, f: FrameResult, jpeg: bool) -> None:
        cam = FRAMES["camera"]
        for w in self.writers:
            w.camera_info(
                TOPICS["camera_info"],
                stamp,
                cam,
                cfg.width,
                cfg.height,
                cfg.fx,
                cfg.fy,
                cfg.cx,
                cfg.cy,
            )
            if jpeg:
                w.compressed_image(TOPICS["image_compressed"], stamp, cam, f.image)
            else:
                rgb = np.frombuffer(f.image, np.uint8).reshape(cfg.height, cfg.width, 3)
                w.image(TOPICS["image"], stamp, cam, rgb)
            w.depth(TOPICS["depth"], stamp, cam, f.depth_mm)
        self.count(TOPICS["camera_info"])
        self.count(TOPICS["image_compressed" if jpeg else "image"])
        self.count(TOPICS["depth"])

    def odometry(self, stamp: int, odom_t_base: F64) -> None:
        for w in self.writers:
            w.odometry(TOPICS["odom"], stamp, FRAMES["odom"], FRAMES["base"], odom_t_base)
            w.tf(stamp, [(FRAMES["odom"], FRAMES["base"], odom_t_base)])
        self.count(TOPICS["odom"])
        self.count(TOPICS["tf"])

    def static_tf(self, stamp: int) -> None:
        transforms = [
            (FRAMES["base"], FRAMES["camera"], base_t_camera()),
            (FRAMES["base"], FRAMES["lidar"], base_t_lidar()),
        ]
        for w in self.writers:
            w.tf(stamp, transforms, static=True)
        self.count(TOPICS["tf_static"])

    def lidar(self, stamp: int, points: NDArray[np.float32]) -> None:
        for w in self.writers:
            w.pointcloud(TOPICS["lidar"], stamp, FRAMES["lidar"], points)
        self.count(TOPICS["lidar"])


def _events(
    n_frames: int, n_scans: int, n_odom: int, cfg: WorldConfig
) -> list[tuple[int, int, int]]:
    """(stamp, kind, index) in time order; kind 0 odometry, 1 lidar, 2 camera."""
    ev = [(s, 0, i) for i, s in enumerate(_stamps(n_odom, cfg.odom_hz))]
    ev += [(s, 1, i) for i, s in enumerate(_stamps(n_scans, cfg.lidar_hz))]
    ev += [(s, 2, i) for i, s in enumerate(_stamps(n_frames, cfg.camera_hz))]
    return sorted(ev)


def _track(it: Iterator[Any], total: int, desc: str, on: bool) -> Iterator[Any]:
    return iter(tqdm(it, total=total, desc=desc, disable=not on, leave=False))


def generate_world(
    out_dir: Path,
    seed: int = 0,
    small: bool = False,
    assets: Path | None = None,
    formats: tuple[str, ...] = ("ros1",),
    odometry: bool = True,
    lidar: bool = True,
    effects: CameraEffects | None = None,
    progress: bool = True,
) -> WorldSummary:
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    for f in formats:
        if f not in LOG_PATHS:
            raise ValueError(f"unknown log format {f!r}; choose from {sorted(LOG_PATHS)}")
        if (out_dir / LOG_PATHS[f]).exists():
            raise FileExistsError(f"{out_dir / LOG_PATHS[f]} exists; use an empty directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    fx = effects or CameraEffects()
    cfg = WorldConfig.small() if small else WorldConfig()
    scans = load_assets(assets, cfg.texture_size) if assets is not None else []
    if len(scans) > cfg.max_assets:
        pick = np.random.default_rng([seed, 5]).choice(len(scans), cfg.max_assets, replace=False)
        scans = [scans[i] for i in sorted(int(i) for i in pick)]
    world = build_world(seed, cfg.n_objects, scans, cfg.texture_size)
    traj = exploration_trajectory(world.layout, cfg.duration_s)
    n_frames = round(cfg.duration_s * cfg.camera_hz)
    n_scans = round(cfg.duration_s * cfg.lidar_hz) if lidar else 0
    n_odom = round(cfg.duration_s * cfg.odom_hz)
    gains, wbs = exposure_sequence(n_frames, np.random.default_rng([seed, 4]))
    camera = RobotCamera(cfg, fx, traj, gains, wbs, seed)
    gt = out_dir / "gt"
    (gt / "masks").mkdir(parents=True, exist_ok=True)

    pool = RenderPool(Context(world, cfg, fx, camera, seed))
    try:
        views = pool.crop_size_views(n_frames)
        choose_targets(
            world.objects, views, cfg.n_targets, cfg.target_min_crop_views,
            np.random.default_rng([seed, 8]),
        )
        targets = world.targets
        photo_jobs = [(kind, o.id) for o in targets for kind in ("train", "query")]
        frames = pool.frames(n_frames)
        photos = pool.photos(photo_jobs)
        counts, best, topics = _record(
            out_dir,
            world,
            cfg,
            fx,
            traj,
            formats,
            odometry,
            n_frames,
            n_scans,
            n_odom,
            frames,
            seed,
            progress,
        )
        photo_records = _write_photos(out_dir, world, cfg, photos, len(photo_jobs), progress)
    finally:
        pool.close()

    write_objects(gt, world.objects, seed)
    (gt / "objects.json").write_text(
        json.dumps([object_record(o) for o in world.objects], indent=1)
    )
    (gt / "photos.json").write_text(json.dumps(photo_records, indent=1))
    visibility = visibility_stats(counts, world.objects)
    (gt / "visibility.json").write_text(json.dumps(visibility, indent=1))
    _contact_sheet(out_dir, world, best, photo_records)
    summary = WorldSummary(
        out_dir,
        seed,
        small,
        len(world.objects),
        [o.name for o in targets],
        n_frames,
        n_scans,
        n_odom if odometry else 0,
        sum(r["kind"] == "train" for r in photo_records),
        sum(r["kind"] == "query" for r in photo_records),
        {f: out_dir / LOG_PATHS[f] for f in formats},
        dict(sorted(topics.items())),
        visibility,
        0.0,
    )
    summary.files = _file_hashes(out_dir)
    _write_world_json(out_dir, summary, cfg, fx, formats, odometry, lidar, traj)
    summary.elapsed_s = time.perf_counter() - t_start
    return summary


def _record(
    out_dir: Path,
    world: World,
    cfg: WorldConfig,
    fx: CameraEffects,
    traj: Trajectory,
    formats: tuple[str, ...],
    odometry: bool,
    n_frames: int,
    n_scans: int,
    n_odom: int,
    frames: Iterator[FrameResult],
    seed: int,
    progress: bool,
) -> tuple[NDArray[np.int64], dict[int, tuple[int, bytes, NDArray[np.uint8]]], dict[str, int]]:
    """Write the logs in time order; returns per-frame visible pixel counts, per target its
    best frame (pixels, mask PNG, decoded image) for the contact sheet, and message counts."""
    gt = out_dir / "gt"
    renderer = world.renderer()
    dirs = beam_directions(azimuth_step_deg=cfg.lidar_azimuth_step_deg)
    odom_stamps = _stamps(n_odom, cfg.odom_hz)
    true2d = [traj.pose2d(i / cfg.odom_hz) for i in range(n_odom)]
    odom = wheel_odometry(true2d, 1 / cfg.odom_hz, np.random.default_rng([seed, 6]))
    counts = np.zeros((n_frames, len(world.objects)), np.int64)
    best: dict[int, tuple[int, bytes, NDArray[np.uint8]]] = {}
    cam_rows, lidar_rows = [], []
    lidar_rng = np.random.default_rng([seed, 7])
    mount_lidar = base_t_lidar()
    with ExitStack() as stack:
        rec = _Recorder(stack, out_dir, formats)
        rec.static_tf(EPOCH_NS)
        bar = tqdm(total=n_frames, desc="robot frames", disable=not progress, leave=False)
        for stamp, kind, i in _events(n_frames, n_scans, n_odom, cfg):
            t = (stamp - EPOCH_NS) / 1e9
            if kind == 0 and odometry:
                rec.odometry(stamp, odom[i])
            elif kind == 1:
                pose = traj.base_pose(t) @ mount_lidar
                rec.lidar(stamp, scan(renderer, pose, dirs, lidar_rng))
                lidar_rows.append((i, stamp, pose))
            elif kind == 2:
                f = next(frames)
                rec.frame(cfg, stamp, f, fx.jpeg)
                (gt / "masks" / f"{i:06d}.png").write_bytes(f.mask_png)
                cam_rows.append((i, stamp, f.world_t_camera))
                counts[i] = f.counts
                for o in world.targets:
                    if f.counts[o.id] > best.get(o.id, (0, b"", None))[0]:
                        best[o.id] = (
                            int(f.counts[o.id]),
                            f.mask_png,
                            _decode(f.image, cfg, fx.jpeg),
                        )
                bar.update(1)
        bar.close()
    write_pose_csv(gt / "camera_poses.csv", "frame", cam_rows)
    write_pose_csv(gt / "lidar_poses.csv", "scan", lidar_rows)
    write_pose_csv(
        gt / "base_poses.csv",
        "sample",
        [(i, s, traj.base_pose(i / cfg.odom_hz)) for i, s in enumerate(odom_stamps)],
    )
    return counts, best, rec.counts


def _decode(image: bytes, cfg: WorldConfig, jpeg: bool) -> NDArray[np.uint8]:
    if jpeg:
        return decode_jpeg(image)
    return np.frombuffer(image, np.uint8).reshape(cfg.height, cfg.width, 3).copy()


def _write_photos(
    out_dir: Path,
    world: World,
    cfg: WorldConfig,
    results: Iterator[list[PhotoResult]],
    n_jobs: int,
    progress: bool,
) -> list[dict[str, Any]]:
    records: list[dict[str, Any]] = []
    for batch in _track(results, n_jobs, "phone photos", progress):
        for r in batch:
            obj = world.objects[r.spec.object_id]
            rel = Path("photos") / r.spec.kind / obj.name / f"{r.spec.index:02d}.jpg"
            (out_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            (out_dir / rel).write_bytes(r.jpeg)
            w, h = (
                (cfg.phone_height, cfg.phone_width)
                if r.spec.portrait
                else (cfg.phone_width, cfg.phone_height)
            )
            k = phone_intrinsics(cfg, w, h)
            records.append(
                {
                    "file": rel.as_posix(),
                    "object": obj.name,
                    "object_id": obj.id,
                    "kind": r.spec.kind,
                    "frame": "world" if r.spec.kind == "query" else "object",
                    "camera_pose": np.round(r.spec.world_t_camera, 6).tolist(),
                    "upright_size": [w, h],
                    "intrinsics_upright": np.round(k, 3).tolist(),
                    "exif_orientation": 6 if r.spec.portrait else 1,
                    **r.spec.meta,
                }
            )
    return records


def _contact_sheet(
    out_dir: Path,
    world: World,
    best: dict[int, tuple[int, bytes, NDArray[np.uint8]]],
    photos: list[dict[str, Any]],
) -> None:
    rows = []
    for o in world.targets[:8]:
        if o.id not in best:
            continue
        _, png, frame = best[o.id]
        mask = np.asarray(
            cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED) == o.id + MASK_OFFSET,
            dtype=np.bool_,
        )
        mine = [p for p in photos if p["object_id"] == o.id]
        files = [out_dir / p["file"] for p in mine if p["kind"] == "query"][:2]
        files += [out_dir / p["file"] for p in mine if p["kind"] == "train"][:2]
        rows.append((f"{o.name} ({o.cls})", frame, mask, files))
    if rows:
        make_contact_sheet(rows, out_dir / "contact_sheet.jpg")


def is_current_world(doc: dict[str, Any], seed: int, small: bool) -> bool:
    """Whether a world.json describes the world generate_world would make now for this seed
    with default effects (a world made under other settings, or before a setting was added,
    is stale)."""
    cfg = WorldConfig.small() if small else WorldConfig()
    now = json.loads(
        json.dumps({"config": cfg.model_dump(), "effects": CameraEffects().model_dump()})
    )
    return (
        doc.get("seed") == seed
        and bool(doc.get("small")) == small
        and doc.get("config") == now["config"]
        and doc.get("effects") == now["effects"]
    )


def _write_world_json(
    out_dir: Path,
    s: WorldSummary,
    cfg: WorldConfig,
    fx: CameraEffects,
    formats: tuple[str, ...],
    odometry: bool,
    lidar: bool,
    traj: Trajectory,
) -> None:
    doc = {
        "seed": s.seed,
        "small": s.small,
        "config": cfg.model_dump(),
        "effects": fx.model_dump(),
        "formats": list(formats),
        "odometry": odometry,
        "lidar": lidar,
        "logs": {f: LOG_PATHS[f] for f in formats},
        "counts": {
            "objects": s.n_objects,
            "targets": len(s.targets),
            "frames": s.n_frames,
            "lidar_scans": s.n_scans,
            "odometry": s.n_odom,
            "train_photos": s.n_train_photos,
            "query_photos": s.n_query_photos,
        },
        "topics": s.topics,
        "frames": FRAMES,
        "stamps": {
            "start_ns": EPOCH_NS,
            "camera_hz": cfg.camera_hz,
            "lidar_hz": cfg.lidar_hz,
            "odom_hz": cfg.odom_hz,
        },
        "world_T_odom": np.round(traj.base_pose(0.0), 6).tolist(),
        "mask_encoding": f"16-bit PNG, 0 = background, value = object id + {MASK_OFFSET}",
        "targets": s.targets,
        "visibility": s.visibility,
        "files": [{"path": p, "sha256": h} for p, h in s.files.items()],
    }
    (out_dir / "world.json").write_text(json.dumps(doc, indent=1))
