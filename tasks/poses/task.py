"""Prefect task: the poses stage of one log, cached on its frames/scans and the pose config."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.logs.manifest import LogEntry
from tasks.poses import PoseConfig, estimate_poses
from tasks.poses.estimate import IMAGE_METHODS, frame_metadata_columns, resolve_method
from tasks.stage_specs import POSES
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage
from tasks.warehouse.store import read_partition


@task(name="estimate-poses", cache_policy=NO_CACHE)
def poses_task(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    frames_fp: str,
    method: str,
    force: bool,
    progress: bool,
    params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """``params``: further PoseConfig fields (``--set poses.NAME=VALUE``)."""
    config = PoseConfig(**{**(params or {}), "method": method})
    values = {"env_id": entry.env_id, "log_id": entry.log_id}

    def compute(fp: str) -> tuple[dict[str, Any], dict[str, Any]]:
        scans = read_partition(warehouse, "scans", values)
        columns = None if config.method in IMAGE_METHODS else frame_metadata_columns()
        frames = read_partition(warehouse, "frames", values, columns)
        if columns is not None and resolve_method(frames, scans, config) in IMAGE_METHODS:
            frames = read_partition(warehouse, "frames", values)  # 'auto' chose RGB-D odometry
        poses, report = estimate_poses(frames, scans, config, fp, progress=progress)
        return {"poses": poses}, asdict(report)

    outcome = run_stage(
        warehouse,
        POSES,
        StageKey(entry.env_id, entry.robot_id, entry.log_id),
        inputs={"frames": frames_fp},
        params=config.model_dump(),
        seed=None,
        compute=compute,
        force=force,
    )
    return outcome.summary()
