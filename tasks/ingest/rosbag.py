"""Ingest a ROS1/ROS2/MCAP log: index the topics, pair RGB with depth and poses, encode frames.

Two passes over the log: the first reads stamps (from the raw header bytes for images), camera
info, TF, odometry and point clouds; the second deserialises only the images that made it into
a frame and hands them to the encoding pool.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tasks.frame_codec import encode_depth_mm
from tasks.ingest.models import IngestOptions
from tasks.ingest.pool import EncodePool, single_threaded_opencv
from tasks.ingest.sync import Pair, first_frames, pair_nearest
from tasks.ingest.tables import FrameRow, Ingested, Pose7, ScanRow
from tasks.ingest.tfbuffer import TfBuffer
from tasks.logs.decode import (
    F32,
    DecodeError,
    EncodedRgb,
    depth_mm_from_compressed,
    depth_mm_from_image,
    encode_rgb_bytes,
    encode_rgb_image,
    intrinsics_from_camera_info,
    pointcloud_xyz,
)
from tasks.logs.errors import IngestError
from tasks.logs.reader import LogReader, header_stamp_ns, message_stamp_ns
from tasks.logs.topics import ChosenTopics, ImageTopic, choose_topics
from tasks.transforms import matrix_to_pose7

MAX_CORRUPT_FRACTION = 0.5


@dataclass
class TopicHealth:
    """Messages seen and corrupt per topic; a topic more than half corrupt fails the log."""

    log: Path
    seen: Counter[str] = field(default_factory=Counter)
    corrupt: Counter[str] = field(default_factory=Counter)
    first_error: dict[str, str] = field(default_factory=dict)

    def ok(self, topic: str) -> None:
        self.seen[topic] += 1

    def bad(self, topic: str, exc: Exception) -> None:
        self.seen[topic] += 1
        self.corrupt[topic] += 1
        self.first_error.setdefault(topic, f"{type(exc).__name__}: {exc}")

    def check(self) -> None:
        for topic, n_bad in self.corrupt.items():
            if n_bad > MAX_CORRUPT_FRACTION * self.seen[topic]:
                raise IngestError(
                    f"{n_bad} of {self.seen[topic]} messages on {topic} in {self.log} are corrupt;"
                    f" first error: {self.first_error[topic]}"
                )

    def skipped(self) -> dict[str, int]:
        return {f"corrupt:{t}": n for t, n in sorted(self.corrupt.items())}


@dataclass
class LogIndex:
    rgb: list[tuple[int, int]] = field(default_factory=list)  # (stamp ns, message index)
    depth: list[tuple[int, int]] = field(default_factory=list)
    intrinsics: tuple[float, float, float, float] | None = None
    tf: TfBuffer = field(default_factory=TfBuffer)
    scans: list[tuple[int, str, F32]] = field(default_factory=list)


def _add_tf(index: LogIndex, msg: Any, bag_ns: int, static: bool) -> None:
    for tr in msg.transforms:
        t, r = tr.transform.translation, tr.transform.rotation
        stamp = message_stamp_ns(tr, bag_ns)
        index.tf.add(tr.header.frame_id, tr.child_frame_id, stamp,
                     (t.x, t.y, t.z, r.x, r.y, r.z, r.w), "static" if static else "tf")


def _index(
    reader: LogReader, topics: ChosenTopics, health: TopicHealth, progress: bool
) -> LogIndex:
    index = LogIndex()
    odometry: list[tuple[Any, int]] = []
    wanted = {topics.rgb.topic, topics.depth.topic, topics.camera_info, topics.odom,
              topics.lidar, *topics.tf, *topics.tf_static} - {None}
    conns = [c for c in reader.connections if c.topic in wanted]
    counts = Counter[str]()
    total = sum(c.msgcount for c in conns)
    for conn, bag_ns, raw in tqdm(reader.messages(conns), total=total, disable=not progress,
                                  desc="index", unit="msg"):
        topic = conn.topic
        n = counts[topic]
        counts[topic] += 1
        if topic in (topics.rgb.topic, topics.depth.topic):
            stamp = header_stamp_ns(raw, reader.ros1) or bag_ns
            (index.rgb if topic == topics.rgb.topic else index.depth).append((stamp, n))
            continue
        try:
            msg = reader.deserialize(raw, conn.msgtype)
            if topic == topics.camera_info:
                if index.intrinsics is None:
                    index.intrinsics = intrinsics_from_camera_info(msg)
            elif topic == topics.odom:
                odometry.append((msg, message_stamp_ns(msg, bag_ns)))
            elif topic == topics.lidar:
                index.scans.append((message_stamp_ns(msg, bag_ns), str(msg.header.frame_id),
                                    pointcloud_xyz(msg)))
            else:
                _add_tf(index, msg, bag_ns, static=topic in topics.tf_static)
        except Exception as exc:  # garbled bytes raise from any layer of rosbags or numpy
            health.bad(topic, exc)
            continue
        health.ok(topic)
    for msg, stamp in odometry:  # after /tf, so an edge published on both keeps its TF samples
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        index.tf.add(msg.header.frame_id, msg.child_frame_id or "base_link", stamp,
                     (p.x, p.y, p.z, q.x, q.y, q.z, q.w), "odometry")
    return index


def _time_range(stamps: list[tuple[int, int]]) -> str:
    lo, hi = min(s for s, _ in stamps), max(s for s, _ in stamps)
    return f"[{lo * 1e-9:.3f} s, {hi * 1e-9:.3f} s]"


def _plan(
    index: LogIndex, topics: ChosenTopics, options: IngestOptions, log: Path
) -> tuple[list[Pair], int]:
    """The frames to build (after stride and max_frames), and how many RGB images before the
    last of them had no depth within tolerance."""
    rgb_t, depth_t = topics.rgb.topic, topics.depth.topic
    for name, stamps in ((rgb_t, index.rgb), (depth_t, index.depth)):
        if not stamps:
            raise IngestError(f"topic {name} in {log} has no messages")
    tol = options.sync_tolerance_ns
    r_lo, r_hi = min(index.rgb)[0], max(index.rgb)[0]
    d_lo, d_hi = min(index.depth)[0], max(index.depth)[0]
    if r_hi < d_lo - tol or d_hi < r_lo - tol:
        raise IngestError(
            f"RGB and depth timestamps do not overlap in {log}: {rgb_t} spans "
            f"{_time_range(index.rgb)}, {depth_t} spans {_time_range(index.depth)}"
        )
    pairs, unmatched = pair_nearest(
        sorted(index.rgb)[:: options.frame_stride], sorted(index.depth), tol)
    if not pairs:
        raise IngestError(
            f"no RGB frame on {rgb_t} in {log} has a depth image on {depth_t} within "
            f"{options.sync_tolerance_ms} ms"
        )
    return first_frames(pairs, unmatched, options.max_frames)


def _rgb_job(topic: ImageTopic, msg: Any) -> Callable[[], EncodedRgb]:
    if topic.compressed:
        data = bytes(msg.data)
        return lambda: encode_rgb_bytes(data)
    return lambda: encode_rgb_image(msg)


def _depth_mm(topic: ImageTopic, msg: Any) -> bytes:
    if not topic.compressed:
        return encode_depth_mm(depth_mm_from_image(msg))
    return encode_depth_mm(depth_mm_from_compressed(str(msg.format), bytes(msg.data)))


@dataclass
class Decoded:
    rgb: dict[int, tuple[str, int, Future[EncodedRgb]]] = field(default_factory=dict)
    depth: dict[int, Future[bytes]] = field(default_factory=dict)


def _decode(
    reader: LogReader, topics: ChosenTopics, pairs: list[Pair], health: TopicHealth,
    pool: EncodePool, progress: bool,
) -> Decoded:
    """Deserialise the paired images (here: rosbags is pure Python) and queue their encoding."""
    need_rgb = {p.rgb_index for p in pairs}
    need_depth = {p.depth_index for p in pairs}
    out = Decoded()
    counts = Counter[str]()
    conns = [c for c in reader.connections if c.topic in (topics.rgb.topic, topics.depth.topic)]
    bar = tqdm(total=len(need_rgb) + len(need_depth), disable=not progress, desc="decode",
               unit="img")
    with bar:
        for conn, bag_ns, raw in reader.messages(conns):
            is_rgb = conn.topic == topics.rgb.topic
            n = counts[conn.topic]
            counts[conn.topic] += 1
            if n not in (need_rgb if is_rgb else need_depth):
                continue
            bar.update()
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                health.bad(conn.topic, exc)
                continue
            if is_rgb:
                frame_id = str(msg.header.frame_id)
                out.rgb[n] = (frame_id, message_stamp_ns(msg, bag_ns),
                              pool.submit(_rgb_job(topics.rgb, msg)))
            else:
                out.depth[n] = pool.submit(partial(_depth_mm, topics.depth, msg))
            if len(out.rgb) + len(out.depth) == len(need_rgb) + len(need_depth):
                break
    return out


def _result(future: Future[Any], topic: str, health: TopicHealth) -> Any | None:
    try:
        value = future.result()
    except DecodeError as exc:
        health.bad(topic, exc)
        return None
    health.ok(topic)
    return value


def _pose(
    tf: TfBuffer, world: str, camera: str, stamp: int, tol: int, allow_static: bool
) -> tuple[Pose7 | None, str | None]:
    found = tf.lookup(world, camera, stamp, tol)
    if found is None:
        return None, None
    matrix, sources = found
    if sources <= {"static"} and not allow_static:
        return None, None  # a static chain (base -> camera) says nothing about motion
    return matrix_to_pose7(matrix), "odometry" if "odometry" in sources else "tf"


def _world_frame(tf: TfBuffer, camera: str, options: IngestOptions, log: Path) -> str | None:
    if camera not in tf.frames:
        return None
    if options.world_frame is not None:
        if options.world_frame.strip("/") not in tf.frames:
            raise IngestError(f"world frame {options.world_frame} is not in the TF tree of {log};"
                              f" frames: {sorted(tf.frames)}")
        return options.world_frame.strip("/")
    return tf.root(camera)


def _scan_rows(
    index: LogIndex, camera: str, world: str | None, last_ns: int | None, tol: int
) -> list[ScanRow]:
    rows: list[ScanRow] = []
    for stamp, frame, xyz in sorted(index.scans, key=lambda s: s[0]):
        if last_ns is not None and stamp > last_ns + tol:
            break
        found = index.tf.lookup(camera, frame, stamp, tol, static_only=True)
        odom = None if world is None else _pose(index.tf, world, frame, stamp, tol, False)[0]
        rows.append(ScanRow(len(rows), stamp, frame, len(xyz), xyz.astype("<f4").tobytes(),
                            None if found is None else found[0].reshape(-1).tolist(), odom))
    return rows


def ingest_bag(path: Path, kind: str, options: IngestOptions, progress: bool) -> Ingested:
    with LogReader(path, kind) as reader:
        topics = choose_topics(reader, options.topic_overrides())
        health = TopicHealth(path)
        index = _index(reader, topics, health, progress)
        intr = options.intrinsics or index.intrinsics
        if intr is None:
            raise IngestError(f"no camera info for {topics.rgb.topic} in {path} (CameraInfo topics:"
                              f" {topics.camera_info or 'none'}); pass --intrinsics fx,fy,cx,cy")
        pairs, n_unsynced = _plan(index, topics, options, path)
        with single_threaded_opencv(), EncodePool() as pool:
            decoded = _decode(reader, topics, pairs, health, pool, progress)
            depth = {i: _result(f, topics.depth.topic, health) for i, f in decoded.depth.items()}
            rgb = {i: (fid, st, _result(f, topics.rgb.topic, health))
                   for i, (fid, st, f) in decoded.rgb.items()}
    health.check()
    skipped = Counter({"no_depth_within_tolerance": n_unsynced})
    camera = options.camera_frame or next((fid for fid, _, _ in rgb.values() if fid), "camera")
    camera = camera.strip("/")
    world = _world_frame(index.tf, camera, options, path)
    rows: list[FrameRow] = []
    sources: set[str] = set()
    for pair in pairs:
        _, stamp, enc = rgb.get(pair.rgb_index, ("", 0, None))
        depth_mm = depth.get(pair.depth_index)
        if enc is None or depth_mm is None:
            skipped["frames_with_corrupt_image"] += 1
            continue
        pose, source = (None, None)
        if world is not None:
            pose, source = _pose(index.tf, world, camera, stamp, options.odom_tolerance_ns,
                                 allow_static=options.world_frame is not None)
            if source is None:
                skipped["no_pose_within_tolerance"] += 1
            else:
                sources.add(source)
        rows.append(FrameRow(pair.rgb_index, stamp, camera, *intr, enc, pair.depth_stamp_ns,
                             depth_mm, pose, source))
    if world is None and index.tf.edges:
        skipped["no_pose_camera_frame_not_in_tf_tree"] = len(rows)
    last_ns = rows[-1].stamp_ns if rows and options.max_frames is not None else None
    scans = _scan_rows(index, camera, world, last_ns, options.odom_tolerance_ns)
    skipped.update(health.skipped())
    return Ingested(
        rows=rows, scans=scans, topics=topics.as_dict(), n_rgb=len(index.rgb),
        skipped={k: v for k, v in sorted(skipped.items()) if v},
        pose_source="odometry" if "odometry" in sources else ("tf" if sources else None),
    )
