"""`bridgenav bench map`: pipeline speed on 7-Scenes per deblur option, map quality on the world.

The speed benchmark runs the real stage functions (the bodies of the Prefect tasks, with their
Parquet writes and cache bookkeeping) in one process on a temporary warehouse, so it measures
the pipeline and not Prefect's start-up.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from tasks.benchmark.ceilings import fused_instance_voxels, map_ceilings, true_segments
from tasks.benchmark.ground_truth import (
    LINK_TOLERANCE_VOXELS,
    WorldTruth,
    crop_label_accuracy,
    crop_view_frames,
    depth_by_gt_frame,
    match_map,
    observed_samples,
    recall_by_crop_views,
    voxel_size,
)
from tasks.benchmark.map_geometry import score_on_map_geometry
from tasks.crops.log import CropConfig
from tasks.crops.task import crops_task
from tasks.deblur.task import deblur_task, train_deblur_task
from tasks.ingest.task import ingest_task
from tasks.logs.fixtures import sevenscenes_to_log
from tasks.logs.manifest import LogEntry
from tasks.mapping.config import MapConfig
from tasks.mapping.task import map_task
from tasks.poses.task import poses_task
from tasks.segment.task import segment_task
from tasks.warehouse.store import read_partition, read_table
from tasks.world.generate import generate_world

#: An object counts as shown at crop size when this many frames show it so ("several frames").
SHOWN_MIN_FRAMES = 3


def _timed(fn: Any, *args: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def run_pipeline_timed(
    warehouse: Path,
    entry: LogEntry,
    deblur: str,
    seed: int = 0,
    params: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Every stage of `bridgenav run` on one log, with each stage's wall time; ``params`` holds
    stage parameter overrides as `bridgenav run --set` gives them (poses, segment, map, crops)."""
    params = params or {}
    times: dict[str, float] = {}
    ing, times["ingest"] = _timed(ingest_task.fn, warehouse, entry, {}, False, False)
    pos, times["poses"] = _timed(
        poses_task.fn,
        warehouse,
        entry,
        ing["fingerprint"],
        "auto",
        False,
        False,
        params.get("poses", {}),
    )
    base = {"frames": ing["fingerprint"], "poses": pos["fingerprint"]}
    model = None
    if deblur == "learned":
        model, times["train_deblur"] = _timed(
            train_deblur_task.fn,
            warehouse,
            entry.env_id,
            [entry],
            {entry.log_id: ing["fingerprint"]},
            seed,
            False,
        )
    if deblur != "none":
        deb, times["deblur"] = _timed(
            deblur_task.fn, warehouse, entry, base["frames"], deblur, model, False, False
        )
        base["deblurred"] = deb["fingerprint"]
    seg, times["segment"] = _timed(
        segment_task.fn, warehouse, entry, base, deblur, params.get("segment", {}), False, False
    )
    built, times["map"] = _timed(
        map_task.fn,
        warehouse,
        entry.env_id,
        [entry],
        {entry.log_id: seg["fingerprint"] + ":" + base["poses"]},
        deblur,
        params.get("map", {}),
        False,
        False,
    )
    crops, times["crops"] = _timed(
        crops_task.fn,
        warehouse,
        entry,
        {**base, "map": built["fingerprint"]},
        deblur,
        built["map_version"],
        params.get("map", {}),
        params.get("crops", {}),
        False,
        False,
    )
    n = int(ing.get("n_frames") or 0) or _frame_count(warehouse, entry)
    pipeline_s = sum(v for k, v in times.items() if k != "train_deblur")
    return {
        "frames": n,
        "wall_s": round(pipeline_s, 2),
        "frames_per_s": round(n / pipeline_s, 1) if pipeline_s else None,
        "stage_s": {k: round(v, 2) for k, v in times.items()},
        "stage_share": {
            k: round(v / pipeline_s, 3) for k, v in times.items() if k != "train_deblur"
        },
        "instances": built.get("instances"),
        "crops": crops["rows"],
    }


def _frame_count(warehouse: Path, entry: LogEntry) -> int:
    values = {"env_id": entry.env_id, "log_id": entry.log_id}
    return int(read_partition(warehouse, "poses", values).num_rows)


def bench_map_speed(
    data_root: Path,
    n_frames: int = 600,
    deblur_options: tuple[str, ...] = ("none", "classical", "learned"),
    params: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """7-Scenes as a compressed ROS1 bag with TF (as robots record it), raw to crops."""
    src = data_root / "sevenscenes-redkitchen"
    out: dict[str, Any] = {"log": f"7-Scenes redkitchen, {n_frames} frames, ros1 compressed + tf"}
    with tempfile.TemporaryDirectory(prefix="bridgenav-bench-map-") as tmp:
        bag = sevenscenes_to_log(
            src, Path(tmp) / "kitchen.bag", "ros1", with_tf=True, n_frames=n_frames, compressed=True
        )
        for deblur in deblur_options:
            wh = Path(tmp) / f"wh-{deblur}"
            entry = LogEntry(bag, "bench", "kitchen", "kitchen")
            out[f"deblur={deblur}"] = run_pipeline_timed(wh, entry, deblur, params=params)
    return out


def bench_map_quality(
    world: Path, deblur: str = "none", params: dict[str, dict[str, Any]] | None = None
) -> dict[str, Any]:
    """The world's log raw -> crops, then instances and crops against its ground truth."""
    truth = WorldTruth(world)
    bag = next(p for p in sorted(world.iterdir()) if p.suffix == ".bag")
    with tempfile.TemporaryDirectory(prefix="bridgenav-bench-world-") as tmp:
        wh = Path(tmp)
        entry = LogEntry(bag, "bench", "world", "world")
        timing = run_pipeline_timed(wh, entry, deblur, params=params)
        built = next(r for r in _stage_partitions(wh, "map"))
        voxels = read_partition(wh, "voxels", built)
        crops = read_partition(wh, "crops", {**built, "log_id": "world"})
        poses = read_partition(wh, "poses", {"env_id": "world", "log_id": "world"})
        frames = read_partition(wh, "frames", {"env_id": "world", "log_id": "world"})
        seen = observed_samples(truth, *depth_by_gt_frame(truth, frames), voxel_size(voxels))
        whole = match_map(truth, voxels, poses)
        matched = match_map(truth, voxels, poses, seen)
        near = match_map(truth, voxels, poses, seen, tolerance_voxels=LINK_TOLERANCE_VOXELS)
        labels = crop_label_accuracy(truth, crops, matched["object_of_instance"])
        near_labels = crop_label_accuracy(truth, crops, near["object_of_instance"])
        segments = read_partition(
            wh, "segments", {"env_id": "world", "log_id": "world", "deblur": deblur}
        )
        map_config = MapConfig.model_validate((params or {}).get("map", {}))
        masks = true_segments(truth, frames)
        masks_on_poses = fused_instance_voxels(frames, poses, masks, map_config)
        ceilings = map_ceilings(
            truth, frames, poses, segments, seen, map_config, masks, masks_on_poses
        )
        geometry = score_on_map_geometry(truth, voxels, masks_on_poses, poses, seen)
        geometry_labels = crop_label_accuracy(truth, crops, geometry.pop("object_of_instance"))
    rule = CropConfig.model_validate((params or {}).get("crops", {}))
    views = crop_view_frames(
        truth, frames["stamp_ns"].to_pylist(), rule.min_side_px, rule.min_area_px
    )
    instance_of = {g: m for m, g in near["object_of_instance"].items()}
    by_name = {o["name"]: int(o["id"]) for o in truth.objects}
    frames_per_target = {}
    for name in truth.targets:
        inst = instance_of.get(by_name[name])
        rows = (
            []
            if inst is None
            else [
                f
                for f, i in zip(
                    crops["frame_idx"].to_pylist(), crops["instance_id"].to_pylist(), strict=True
                )
                if i == inst
            ]
        )
        frames_per_target[name] = len(set(rows))
    return {
        "instances": {k: matched[k] for k in ("precision", "recall", "mean_iou")}
        | {
            "n_map_instances": matched["n_instances"],
            "n_gt_objects": matched["n_objects"],
            "rule": "objects above 5 cm that a frame saw, one-to-one voxel IoU matching against "
            "the part of their surface the frames saw (inside the object's mask, within 3 cm "
            "of the measured depth)",
        },
        "instances_within_one_voxel": {k: near[k] for k in ("precision", "recall", "mean_iou")}
        | {
            "rule": "as 'instances', a voxel overlapping an object when within one voxel of its "
            "seen surface (an instance and an object overlap by the smaller of the two counts)",
        },
        "recall_by_crop_views": {
            "strict": recall_by_crop_views(matched, views, SHOWN_MIN_FRAMES),
            "within_one_voxel": recall_by_crop_views(near, views, SHOWN_MIN_FRAMES),
            "rule": f"the objects of 'instances' recall split into those that >= "
            f"{SHOWN_MIN_FRAMES} frames show at crop size (their ground-truth mask's box passes "
            "the crop size rule) and the rest",
        },
        "instances_on_map_geometry": geometry
        | {
            "label_accuracy": geometry_labels["accuracy"],
            "wrong_labels": geometry_labels["wrong"],
            "rule": "the map's instance labels on its own geometry: against the world's object "
            "masks fused by the map stage (these parameters) on the same poses, each of that "
            "map's instances standing for the object whose seen surface holds most of its "
            "voxels; one-to-one voxel IoU matching over objects above 5 cm there; "
            "label_accuracy as crops.label_accuracy with this matching",
        },
        "instances_whole_surface": {k: whole[k] for k in ("precision", "recall", "mean_iou")}
        | {
            "n_gt_objects": whole["n_objects"],
            "rule": "every object above 5 cm, against its whole surface (seen or not)",
        },
        "ceilings": ceilings,
        "crops": {
            "n_crops": crops.num_rows,
            "n_frames": timing["frames"],
            "label_accuracy": labels["accuracy"],
            "label_accuracy_within_one_voxel": near_labels["accuracy"],
            "wrong_labels": labels["wrong"],
            "wrong_labels_within_one_voxel": near_labels["wrong"],
            "label_rule": "a crop is right when its instance is the one matched to the object "
            "covering most of its box ('instances' matching; the second figure with the "
            "within-one-voxel matching, which also gives target_crop_frames; "
            "target_crop_frames_on_truth: frames whose ground-truth box of the target passes "
            "the crop size rule); wrong_labels counts the others by why: a box showing no "
            "object, an instance matched to no object, or to another object than the box's",
            "instances_with_crops": len(set(crops["instance_id"].to_pylist())),
            "target_crop_frames": frames_per_target,
            "target_crop_frames_on_truth": {name: views[by_name[name]] for name in truth.targets},
            "targets_with_crops": sum(1 for v in frames_per_target.values() if v > 0),
        },
        "timing": timing,
    }


def _stage_partitions(root: Path, stage: str) -> list[dict[str, Any]]:
    runs = read_table(root, "stage_runs", filters=[("stage", "=", stage)])
    return [json.loads(p) for p in runs["partition_json"].to_pylist()]


def run_bench_map(
    data_root: Path,
    n_frames: int,
    deblur_options: tuple[str, ...],
    world: Path | None,
    params: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    out: dict[str, Any] = {
        "params": {k: v for k, v in (params or {}).items() if v},
        "speed_7scenes": bench_map_speed(data_root, n_frames, deblur_options, params),
    }
    if world is None:
        with tempfile.TemporaryDirectory(prefix="bridgenav-bench-worldgen-") as tmp:
            generate_world(Path(tmp) / "world", seed=0, progress=False)
            out["demo_world"] = bench_map_quality(Path(tmp) / "world", params=params)
    else:
        out["demo_world"] = bench_map_quality(world, params=params)
    return out
