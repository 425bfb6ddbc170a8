"""Ingest a 7-Scenes or TUM frame folder: JPEG files pass through as they are, depth PNGs are
read into millimetres (TUM stores 5000 units per metre) and stored as the frames table encodes
depth."""

from __future__ import annotations

from collections import Counter
from functools import partial
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from tasks.frame_codec import encode_depth_mm
from tasks.ingest.models import IngestOptions
from tasks.ingest.pool import EncodePool, single_threaded_opencv
from tasks.ingest.sync import first_frames, pair_nearest
from tasks.ingest.tables import FrameRow, Ingested, Pose7
from tasks.ingest.tfbuffer import Edge
from tasks.logs.decode import (
    DecodeError,
    EncodedRgb,
    depth_mm_from_metres,
    encode_rgb_bytes,
)
from tasks.logs.errors import IngestError
from tasks.logs.folders import MM_PER_METRE, FolderListing, list_sevenscenes, list_tum
from tasks.transforms import matrix_to_pose7

CAMERA_FRAME = "camera"


def rgb_from_file(path: Path) -> EncodedRgb:
    return encode_rgb_bytes(path.read_bytes())


def depth_mm_from_file(path: Path, per_metre: float) -> bytes:
    data = path.read_bytes()
    if not data:
        raise DecodeError(f"{path} is empty")  # cv2.imdecode asserts on an empty buffer
    raw = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.ndim != 2:
        raise DecodeError(f"{path} is not a single-channel depth image")
    if per_metre == MM_PER_METRE and raw.dtype == np.uint16:
        return encode_depth_mm(np.asarray(raw, dtype=np.uint16))  # millimetres, value for value
    return encode_depth_mm(depth_mm_from_metres(raw.astype(np.float64) / per_metre))


def ingest_folder(path: Path, kind: str, options: IngestOptions, progress: bool) -> Ingested:
    listing: FolderListing = list_sevenscenes(path) if kind == "7scenes" else list_tum(path)
    if not listing.rgb or not listing.depth:
        raise IngestError(f"{kind} folder {path} lists {len(listing.rgb)} RGB and "
                          f"{len(listing.depth)} depth images")
    pairs, unmatched = pair_nearest(
        [(s, i) for i, (s, _) in enumerate(listing.rgb)][:: options.frame_stride],
        [(s, i) for i, (s, _) in enumerate(listing.depth)], options.sync_tolerance_ns)
    if not pairs:
        raise IngestError(f"no RGB image in {path} has a depth image within "
                          f"{options.sync_tolerance_ms} ms")
    pairs, n_unsynced = first_frames(pairs, unmatched, options.max_frames)
    skipped = Counter({"no_depth_within_tolerance": n_unsynced})
    trajectory = Edge("world", "dataset")
    for sample_ns, sample in listing.poses:
        trajectory.add(sample_ns, sample)
    fx, fy, cx, cy = options.intrinsics or listing.intrinsics
    camera = options.camera_frame or CAMERA_FRAME
    rows = []
    with single_threaded_opencv(), EncodePool() as pool:
        jobs = [
            (pair,
             pool.submit(partial(rgb_from_file, listing.rgb[pair.rgb_index][1])),
             pool.submit(partial(depth_mm_from_file, listing.depth[pair.depth_index][1],
                                 listing.depth_per_metre)))
            for pair in pairs
        ]
        for pair, rgb_job, depth_job in tqdm(jobs, disable=not progress, desc="frames",
                                             unit="frame"):
            try:
                rgb, depth = rgb_job.result(), depth_job.result()
            except (DecodeError, OSError) as exc:
                skipped[f"corrupt:{type(exc).__name__}"] += 1
                continue
            pose: Pose7 | None = None
            if listing.poses:
                m = trajectory.at(pair.rgb_stamp_ns, options.odom_tolerance_ns)
                pose = None if m is None else matrix_to_pose7(m)
                skipped["no_pose_within_tolerance"] += pose is None
            rows.append(FrameRow(listing.frame_numbers[pair.rgb_index], pair.rgb_stamp_ns,
                                 camera, fx, fy, cx, cy, rgb, pair.depth_stamp_ns, depth, pose,
                                 "dataset"))
    return Ingested(
        rows=rows, scans=[], topics={"rgb": str(path), "depth": str(path)},
        n_rgb=len(listing.rgb), skipped={k: v for k, v in sorted(skipped.items()) if v},
        pose_source="dataset" if any(r.pose is not None for r in rows) else None,
    )
