"""The demo world's ground truth, read only by benchmarks: objects, their surfaces, masks."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tasks.mapping.evaluate import match_instances
from tasks.transforms import umeyama_se3

MASK_OFFSET = 1  # gt mask value = object id + 1; 0 is background
OBJECT_MIN_EXTENT_M = 0.05


def read_ply_points(path: Path) -> NDArray[np.float32]:
    """Vertices of a binary little-endian PLY with float x, y, z (the world's point files)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    n = int(
        next(line.split()[2] for line in header.splitlines() if line.startswith("element vertex"))
    )
    return np.frombuffer(data, dtype="<f4", count=3 * n, offset=end).reshape(n, 3)


@dataclass(frozen=True)
class WorldTruth:
    root: Path

    @cached_property
    def objects(self) -> list[dict[str, Any]]:
        return list(json.loads((self.root / "gt" / "objects.json").read_text()))

    @cached_property
    def targets(self) -> list[str]:
        return sorted(o["name"] for o in self.objects if o["is_target"])

    @cached_property
    def frame_of_stamp(self) -> dict[int, int]:
        with (self.root / "gt" / "camera_poses.csv").open(newline="") as fh:
            return {int(r["stamp_ns"]): int(r["frame"]) for r in csv.DictReader(fh)}

    def mask(self, frame: int) -> NDArray[np.int32]:
        m = cv2.imread(str(self.root / "gt" / "masks" / f"{frame:06d}.png"), cv2.IMREAD_UNCHANGED)
        if m is None:
            raise FileNotFoundError(f"ground-truth mask of frame {frame} missing")
        return np.asarray(m, dtype=np.int32) - MASK_OFFSET  # -1 = background

    @cached_property
    def camera_positions(self) -> dict[int, NDArray[np.float64]]:
        """stamp_ns -> camera position in the world frame."""
        with (self.root / "gt" / "camera_poses.csv").open(newline="") as fh:
            return {
                int(r["stamp_ns"]): np.array([float(r["m03"]), float(r["m13"]), float(r["m23"])])
                for r in csv.DictReader(fh)
            }

    def voxels(
        self, voxel_size: float, map_t_world: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Voxel indices of every object's surface samples (in the map's frame when a transform
        is given), with the object id of each."""
        ijk, ids = [], []
        for o in self.objects:
            pts = read_ply_points(self.root / o["points"]).astype(np.float64)
            if map_t_world is not None:
                pts = pts @ map_t_world[:3, :3].T + map_t_world[:3, 3]
            keys = np.unique(np.floor(pts / voxel_size).astype(np.int32), axis=0)
            ijk.append(keys)
            ids.append(np.full(len(keys), int(o["id"]), np.int32))
        return np.concatenate(ijk), np.concatenate(ids)


def instance_voxels(voxels: pa.Table) -> tuple[NDArray[np.int32], NDArray[np.int32], float]:
    layer = np.asarray(voxels["layer"].to_numpy(zero_copy_only=False))
    inst = layer == "instance"
    ijk = np.stack([voxels[c].to_numpy()[inst] for c in ("ix", "iy", "iz")], axis=1)
    ids = voxels["instance_id"].to_numpy(zero_copy_only=False)[inst].astype(np.int32)
    size = float(voxels["voxel_size"].to_numpy()[inst][0]) if inst.any() else 0.02
    return ijk.astype(np.int32), ids, size


def map_from_world(truth: WorldTruth, poses: pa.Table) -> NDArray[np.float64]:
    """The rigid transform taking world coordinates into the map's frame (odometry frames start
    wherever the robot did), fitted on camera positions at matching stamps."""
    stamps = poses["stamp_ns"].to_pylist()
    est = np.stack([poses[c].to_numpy() for c in ("x", "y", "z")], axis=1)
    keep = [i for i, s in enumerate(stamps) if int(s) in truth.camera_positions]
    if len(keep) < 3:
        raise ValueError("fewer than 3 frames of the log have ground-truth camera poses")
    gt = np.stack([truth.camera_positions[int(stamps[i])] for i in keep])
    return umeyama_se3(gt, est[keep])


def match_map(truth: WorldTruth, voxels: pa.Table, poses: pa.Table | None = None) -> dict[str, Any]:
    """Instance precision/recall/IoU against objects above 5 cm, and instance -> object id."""
    ijk, ids, size = instance_voxels(voxels)
    align = map_from_world(truth, poses) if poses is not None else None
    gt_ijk, gt_ids = truth.voxels(size, align)
    result = match_instances(ijk, ids, gt_ijk, gt_ids, size, min_extent_m=OBJECT_MIN_EXTENT_M)
    everything = match_instances(ijk, ids, gt_ijk, gt_ids, size)
    result["object_of_instance"] = {int(m): int(g) for m, g, _ in everything["matches"]}
    result["n_instances"] = len(np.unique(ids))
    result["n_objects"] = len(truth.objects)
    return result


def links_from_truth(truth: WorldTruth, object_of_instance: dict[int, int]) -> dict[str, int]:
    """Target object name -> the map instance matched to it (benchmark mode)."""
    instance_of = {g: m for m, g in object_of_instance.items()}
    by_name = {o["name"]: int(o["id"]) for o in truth.objects}
    return {
        name: instance_of[by_name[name]] for name in truth.targets if by_name[name] in instance_of
    }


def crop_label_accuracy(
    truth: WorldTruth, crops: pa.Table, object_of_instance: dict[int, int]
) -> dict[str, Any]:
    """Share of crops whose instance is the one matched to the object covering most of the box."""
    cols = crops.select(["stamp_ns", "instance_id", "x0", "y0", "x1", "y1"]).to_pydict()
    correct = 0
    masks: dict[int, NDArray[np.int32]] = {}
    for i, stamp in enumerate(cols["stamp_ns"]):
        frame = truth.frame_of_stamp.get(int(stamp))
        if frame is None:
            continue
        if frame not in masks:
            masks = {frame: truth.mask(frame)}
        box = masks[frame][cols["y0"][i] : cols["y1"][i], cols["x0"][i] : cols["x1"][i]]
        ids = box[box >= 0]
        if ids.size == 0:
            continue
        majority = int(np.bincount(ids).argmax())
        correct += object_of_instance.get(int(cols["instance_id"][i])) == majority
    n = len(cols["stamp_ns"])
    return {"crops": n, "correctly_labelled": correct, "accuracy": correct / n if n else 0.0}
