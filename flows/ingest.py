"""Flow ``ingest``: read each log into frames/scans, then estimate a camera pose per frame."""

from __future__ import annotations

from typing import Any

from prefect import flow

from tasks.ingest.task import ingest_task
from tasks.logs.manifest import LogEntry
from tasks.poses.task import poses_task
from tasks.warehouse.catalog import refresh_catalog
from tasks.warehouse.location import WarehouseRoot


@flow(name="ingest", log_prints=False)
def ingest_flow(
    warehouse: WarehouseRoot,
    logs: list[LogEntry],
    options: dict[str, Any] | None = None,
    pose_method: str = "auto",
    force: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    summaries = []
    try:
        for entry in logs:
            ingested = ingest_task(warehouse, entry, options or {}, force, progress)
            posed = poses_task(
                warehouse, entry, ingested["fingerprint"], pose_method, force, progress
            )
            summaries.append(
                {"log": str(entry.path), "log_id": entry.log_id, "ingest": ingested, "poses": posed}
            )
    finally:
        refresh_catalog(warehouse)
    return summaries
