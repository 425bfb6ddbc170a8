"""Prefect task: cut one log's object crops from the environment's instance map."""

from __future__ import annotations

from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.crops.contact_sheet import contact_sheet, contact_sheet_file
from tasks.crops.log import CropConfig, crops_for_log
from tasks.logs.manifest import LogEntry
from tasks.mapping.config import MapConfig
from tasks.mapping.persist import load_map
from tasks.segment.task import deblurred_rgb
from tasks.stage_specs import CROPS
from tasks.warehouse.location import WarehouseRoot, write_bytes_atomic
from tasks.warehouse.stages import StageKey, run_stage
from tasks.warehouse.store import read_partition


@task(name="cut-crops", cache_policy=NO_CACHE)
def crops_task(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    inputs: dict[str, str],
    deblur: str,
    map_version: str,
    map_params: dict[str, Any],
    params: dict[str, Any],
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    config = CropConfig(**params)
    values = {"env_id": entry.env_id, "log_id": entry.log_id, "map_version": map_version}

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        m = load_map(
            read_partition(warehouse, "voxels", values),
            read_partition(warehouse, "instances", values),
            MapConfig(**map_params),
        )
        frames = read_partition(warehouse, "frames", values)
        poses = read_partition(warehouse, "poses", values)
        table = crops_for_log(
            frames,
            poses,
            m,
            config,
            map_version,
            fp,
            deblur=deblur,
            rgb_override=deblurred_rgb(warehouse, entry, deblur),
            progress=progress,
        )
        n_inst = len(set(table["instance_id"].to_pylist()))
        # Written before the crops table, so a crops run that is cached has its sheet too.
        sheet = contact_sheet_file(warehouse, entry.env_id, entry.log_id)
        title = (f"{entry.env_id}/{entry.log_id}, {map_version}: {table.num_rows} crops, "
                 f"{n_inst} instances")
        write_bytes_atomic(sheet, contact_sheet(table, title=title))
        return {"crops": table}, {
            "crops": table.num_rows, "instances_with_crops": n_inst, "contact_sheet": str(sheet),
        }

    outcome = run_stage(
        warehouse,
        CROPS,
        StageKey(entry.env_id, entry.robot_id, entry.log_id),
        inputs=inputs,
        params={**config.model_dump(mode="json"), "deblur": deblur},
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return outcome.summary()
