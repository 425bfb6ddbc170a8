"""Prefect task: fuse an environment's segmented logs into a versioned instance map.

The map's instance ids are matched to those of the environment's previous map version (see
tasks/mapping/lineage.py for which one), so the same object keeps its id from night to night.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.frame_codec import in_frame_order, iter_frames
from tasks.logs.manifest import LogEntry
from tasks.mapping.appearance import instance_histograms, sample_indices
from tasks.mapping.build import LogForMap, build_map
from tasks.mapping.config import MapConfig
from tasks.mapping.identity import MapInstances, match_instances
from tasks.mapping.lineage import Lineage, map_lineage
from tasks.mapping.persist import (
    instance_layer,
    map_instances,
    map_tables,
    match_histograms,
    matches_table,
    relabel,
)
from tasks.stage_specs import MAP
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage, stage_fingerprint
from tasks.warehouse.store import read_partition

APPEARANCE_FRAMES_PER_LOG = 24


def map_version_for(fingerprint: str) -> str:
    return f"map-{fingerprint[:12]}"


def previous_instances(
    warehouse: WarehouseRoot, env_id: str, map_version: str | None, voxel_size: float
) -> MapInstances | None:
    """The matcher's view of an earlier map version; None when there is none to match."""
    if map_version is None:
        return None
    values = {"env_id": env_id, "map_version": map_version}
    voxels = read_partition(warehouse, "voxels", values)
    if voxels.num_rows == 0:
        return None
    histograms = match_histograms(read_partition(warehouse, "instance_matches", values))
    return map_instances(
        voxels, read_partition(warehouse, "instances", values), histograms, voxel_size
    )


def built_histograms(voxels: pa.Table, logs: list[LogForMap]) -> dict[int, NDArray[np.float32]]:
    """Colour histograms of a built map's instances from a sample of each log's frames."""
    _, ids, points = instance_layer(voxels)
    hists: dict[int, NDArray[np.float32]] = {}
    counts: dict[int, NDArray[np.float64]] = {}
    for log in logs:
        frames = in_frame_order(log.frames)
        frames = frames.take(sample_indices(frames.num_rows, APPEARANCE_FRAMES_PER_LOG))
        for inst, h in instance_histograms(points, ids, iter_frames(frames, log.poses)).items():
            counts[inst] = counts.get(inst, 0) + h.astype(np.float64)
    for inst, c in counts.items():
        hists[inst] = (c / c.sum()).astype(np.float32)
    return hists


def match_counts(matches: pa.Table) -> dict[str, int]:
    c = Counter(matches["status"].to_pylist())
    return {"instances": c["matched"] + c["new"], **{s: c[s] for s in ("matched", "new", "gone")}}


@task(name="build-map", cache_policy=NO_CACHE)
def map_task(
    warehouse: WarehouseRoot,
    env_id: str,
    logs: list[LogEntry],
    inputs: dict[str, str],
    deblur: str,
    params: dict[str, Any],
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    config = MapConfig(**params)
    base = {**config.model_dump(mode="json"), "deblur": deblur}

    def fingerprint_of(lineage: Lineage) -> str:
        return stage_fingerprint(MAP, inputs, {**base, **lineage.params()}, None)

    lineage = map_lineage(warehouse, env_id, deblur, fingerprint_of)
    dumped = {**base, **lineage.params()}
    version = map_version_for(fingerprint_of(lineage))
    values = {"env_id": env_id, "map_version": version}

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        parts = []
        for e in logs:
            keys = {"env_id": env_id, "log_id": e.log_id, "deblur": deblur}
            parts.append(
                LogForMap(
                    e.log_id,
                    read_partition(warehouse, "frames", keys),
                    read_partition(warehouse, "poses", keys),
                    read_partition(warehouse, "segments", keys),
                )
            )
        m = build_map(parts, config, progress=progress)
        voxels, instances = map_tables(m, env_id, version, fp)
        histograms = built_histograms(voxels, parts)
        built = map_instances(voxels, instances, histograms, config.voxel_size)
        previous = previous_instances(
            warehouse, env_id, lineage.previous_map_version, config.voxel_size
        )
        relabelling = match_instances(previous, built, lineage.max_used_instance_id)
        matches = matches_table(
            relabelling,
            env_id,
            version,
            lineage.previous_map_version if previous is not None else None,
            histograms,
            fp,
        )
        tables = {
            "voxels": relabel(voxels, relabelling.stable_ids),
            "instances": relabel(instances, relabelling.stable_ids).sort_by("instance_id"),
            "instance_matches": matches,
        }
        return tables, match_counts(matches)

    outcome = run_stage(
        warehouse,
        MAP,
        StageKey(env_id),
        inputs=inputs,
        params=dumped,
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    counts = (
        match_counts(read_partition(warehouse, "instance_matches", values))
        if outcome.cached
        else {}
    )
    return outcome.summary(
        map_version=version, previous_map_version=lineage.previous_map_version, **counts
    )
