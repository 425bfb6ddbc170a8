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

from tasks.crops.boxes import boxes_from_mask
from tasks.frame_codec import decode_depth_m
from tasks.mapping.evaluate import match_instances
from tasks.transforms import umeyama_se3
from tasks.world.ground_truth import MASK_OFFSET

OBJECT_MIN_EXTENT_M = 0.05
#: Which instance is which object (photo links in benchmark mode, crop labels): surfaces may
#: agree to within a voxel, since estimated poses and depth noise put a map's surface up to a
#: voxel off the true one (strict voxel equality misses objects the map does hold).
LINK_TOLERANCE_VOXELS = 1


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

    @cached_property
    def camera_poses(self) -> dict[int, NDArray[np.float64]]:
        """frame -> world_T_camera (optical frame: z forward, x right, y down)."""
        keys = [f"m{r}{c}" for r in range(4) for c in range(4)]
        with (self.root / "gt" / "camera_poses.csv").open(newline="") as fh:
            return {
                int(r["frame"]): np.array([float(r[k]) for k in keys]).reshape(4, 4)
                for r in csv.DictReader(fh)
            }

    @cached_property
    def _points(self) -> dict[int, NDArray[np.float64]]:
        return {}

    def points(self, object_id: int) -> NDArray[np.float64]:
        """The object's surface samples (read once: bench map matches the map three ways)."""
        if object_id not in self._points:
            o = next(o for o in self.objects if int(o["id"]) == object_id)
            pts = read_ply_points(self.root / o["points"]).astype(np.float64)
            pts.flags.writeable = False
            self._points[object_id] = pts
        return self._points[object_id]

    def voxels(
        self,
        voxel_size: float,
        map_t_world: NDArray[np.float64] | None = None,
        observed: dict[int, NDArray[np.bool_]] | None = None,
    ) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Voxel indices of every object's surface samples (in the map's frame when a transform
        is given), with the object id of each; with ``observed`` (object id -> which samples a
        frame saw) only those samples, and objects with none are left out."""
        ijk, ids = [], []
        for o in self.objects:
            pts = self.points(int(o["id"]))
            if observed is not None:
                pts = pts[observed.get(int(o["id"]), np.zeros(len(pts), bool))]
                if len(pts) == 0:
                    continue
            if map_t_world is not None:
                pts = pts @ map_t_world[:3, :3].T + map_t_world[:3, 3]
            keys = np.unique(np.floor(pts / voxel_size).astype(np.int32), axis=0)
            ijk.append(keys)
            ids.append(np.full(len(keys), int(o["id"]), np.int32))
        return np.concatenate(ijk), np.concatenate(ids)


#: A surface sample counts as seen when the measured depth at its pixel is this close to it.
SEEN_DEPTH_TOLERANCE_M = 0.03


def observed_samples(
    truth: WorldTruth,
    depth_of_frame: dict[int, NDArray[np.float32]],
    intrinsics: tuple[float, float, float, float],
    voxel_size: float,
) -> dict[int, NDArray[np.bool_]]:
    """Which surface samples of each object some frame saw: projected inside the object's
    ground-truth mask, with a depth reading within SEEN_DEPTH_TOLERANCE_M of the sample (so
    its back, its underside and anything occluded do not count).  A map can only hold what was
    seen; scoring it against whole surfaces caps IoU near the seen share of an object.

    Samples are tested by ``voxel_size`` cell (the cell's mean point), so every sample of a cell
    is seen or unseen together, as the map's voxels are."""
    fx, fy, cx, cy = intrinsics
    cells: dict[int, tuple[NDArray[np.int64], NDArray[np.float64]]] = {}
    seen: dict[int, NDArray[np.bool_]] = {}
    for o in truth.objects:
        oid = int(o["id"])
        pts = truth.points(oid)
        keys = np.floor(pts / voxel_size).astype(np.int64)
        _, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        n = int(inverse.max()) + 1 if len(inverse) else 0
        centre = np.zeros((n, 3))
        np.add.at(centre, inverse, pts)
        centre /= np.maximum(np.bincount(inverse, minlength=n), 1)[:, None]
        cells[oid] = (inverse, centre)
        seen[oid] = np.zeros(n, bool)
    for frame, depth in depth_of_frame.items():
        pose = truth.camera_poses.get(frame)
        if pose is None:
            continue
        mask = truth.mask(frame)
        h, w = mask.shape
        camera_t_world = np.linalg.inv(pose)
        for oid in np.unique(mask[mask >= 0]).tolist():
            if oid not in cells:
                continue
            centre = cells[oid][1]
            p = centre @ camera_t_world[:3, :3].T + camera_t_world[:3, 3]
            z = p[:, 2]
            front = z > 1e-3
            u = np.full(len(p), -1, np.int64)
            v = np.full(len(p), -1, np.int64)
            u[front] = np.round(fx * p[front, 0] / z[front] + cx).astype(np.int64)
            v[front] = np.round(fy * p[front, 1] / z[front] + cy).astype(np.int64)
            inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            idx = np.flatnonzero(inside)
            on_mask = mask[v[idx], u[idx]] == oid
            measured = depth[v[idx], u[idx]]
            close = np.abs(measured - z[idx]) < SEEN_DEPTH_TOLERANCE_M
            seen[oid][idx[on_mask & close & (measured > 0)]] = True
    return {oid: seen[oid][inverse] for oid, (inverse, _) in cells.items()}


def depth_by_gt_frame(
    truth: WorldTruth, frames: pa.Table
) -> tuple[dict[int, NDArray[np.float32]], tuple[float, float, float, float]]:
    """The log's depth images keyed by the world's frame numbers, and the intrinsics."""
    cols = frames.select(
        ["stamp_ns", "width", "height", "fx", "fy", "cx", "cy", "depth_mm"]
    ).to_pydict()
    depth: dict[int, NDArray[np.float32]] = {}
    for i, stamp in enumerate(cols["stamp_ns"]):
        frame = truth.frame_of_stamp.get(int(stamp))
        if frame is not None:
            shape = (cols["height"][i], cols["width"][i])
            depth[frame] = decode_depth_m(cols["depth_mm"][i], shape)
    if not cols["stamp_ns"]:
        raise ValueError("the log has no frames")
    k = (cols["fx"][0], cols["fy"][0], cols["cx"][0], cols["cy"][0])
    return depth, (float(k[0]), float(k[1]), float(k[2]), float(k[3]))


def voxel_size(voxels: pa.Table) -> float:
    return instance_voxels(voxels)[2]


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


def match_map(
    truth: WorldTruth,
    voxels: pa.Table,
    poses: pa.Table | None = None,
    observed: dict[int, NDArray[np.bool_]] | None = None,
    tolerance_voxels: int = 0,
) -> dict[str, Any]:
    """Instance precision/recall/IoU against objects above 5 cm (their seen surface when
    ``observed`` is given: see observed_samples), and instance -> object id; voxels overlap
    when equal, or within ``tolerance_voxels`` (see match_instances)."""
    ijk, ids, size = instance_voxels(voxels)
    align = map_from_world(truth, poses) if poses is not None else None
    gt_ijk, gt_ids = truth.voxels(size, align, observed)
    result = match_instances(
        ijk, ids, gt_ijk, gt_ids, size, min_extent_m=OBJECT_MIN_EXTENT_M,
        tolerance_voxels=tolerance_voxels,
    )
    everything = match_instances(ijk, ids, gt_ijk, gt_ids, size, tolerance_voxels=tolerance_voxels)
    result["object_of_instance"] = {int(m): int(g) for m, g, _ in everything["matches"]}
    result["n_instances"] = len(np.unique(ids))
    result["n_objects"] = len(np.unique(gt_ids))
    return result


def links_from_truth(truth: WorldTruth, object_of_instance: dict[int, int]) -> dict[str, int]:
    """Target object name -> the map instance matched to it (benchmark mode)."""
    instance_of = {g: m for m, g in object_of_instance.items()}
    by_name = {o["name"]: int(o["id"]) for o in truth.objects}
    return {
        name: instance_of[by_name[name]] for name in truth.targets if by_name[name] in instance_of
    }


def crop_view_frames(
    truth: WorldTruth, stamps: list[int], min_side: int, min_area: int
) -> dict[int, int]:
    """Per object id, the frames of the log in which its ground-truth mask's box passes the crop
    size rule: the most frames a map could give it crops from (a map's rendered box can be
    larger than the object's visible part, so a map may beat it by a few frames)."""
    counts = {int(o["id"]): 0 for o in truth.objects}
    for stamp in stamps:
        frame = truth.frame_of_stamp.get(int(stamp))
        if frame is None:
            continue
        for box in boxes_from_mask(truth.mask(frame) + MASK_OFFSET, min_side, min_area):
            oid = box.instance_id - MASK_OFFSET
            if oid in counts:
                counts[oid] += 1
    return counts


def recall_by_crop_views(
    matched: dict[str, Any], views: dict[int, int], min_frames: int
) -> dict[str, dict[str, float | int]]:
    """match_map's recall split into the objects that at least ``min_frames`` frames show at
    crop size (see crop_view_frames) and the rest: a map is for crops, and an object the log
    never shows that large can give none, whatever the map holds."""
    found = {g for _, g, _ in matched["matches"]}
    out: dict[str, dict[str, float | int]] = {}
    for name, keep in (("shown", True), ("rarely_shown", False)):
        ids = [g for g in matched["objects"] if (views.get(g, 0) >= min_frames) == keep]
        hit = sum(1 for g in ids if g in found)
        out[name] = {"n_objects": len(ids), "recall": hit / len(ids) if ids else 0.0}
    return out


def crop_label_accuracy(
    truth: WorldTruth, crops: pa.Table, object_of_instance: dict[int, int]
) -> dict[str, Any]:
    """Share of crops whose instance is the one matched to the object covering most of the box,
    and why the others are wrong: the box shows no object, the crop's instance is matched to
    no object, or to another object than the box's."""
    cols = crops.select(["stamp_ns", "instance_id", "x0", "y0", "x1", "y1"]).to_pydict()
    wrong = {"no_object_in_box": 0, "instance_unmatched": 0, "another_object": 0}
    correct = 0
    masks: dict[int, NDArray[np.int32]] = {}
    for i, stamp in enumerate(cols["stamp_ns"]):
        frame = truth.frame_of_stamp.get(int(stamp))
        if frame is None:
            raise KeyError(f"crop at stamp {stamp} is of no frame of the world's ground truth")
        if frame not in masks:
            masks = {frame: truth.mask(frame)}
        box = masks[frame][cols["y0"][i] : cols["y1"][i], cols["x0"][i] : cols["x1"][i]]
        ids = box[box >= 0]
        if ids.size == 0:
            wrong["no_object_in_box"] += 1
            continue
        matched = object_of_instance.get(int(cols["instance_id"][i]))
        if matched is None:
            wrong["instance_unmatched"] += 1
        elif matched == int(np.bincount(ids).argmax()):
            correct += 1
        else:
            wrong["another_object"] += 1
    n = len(cols["stamp_ns"])
    return {
        "crops": n,
        "correctly_labelled": correct,
        "accuracy": correct / n if n else 0.0,
        "wrong": wrong,
    }
