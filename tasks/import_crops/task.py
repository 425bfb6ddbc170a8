"""Prefect task: import an external crop dataset as an environment's map, crops, photos, links."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.import_crops.dataset import import_crop_dataset
from tasks.photos.task import merge_photos
from tasks.stage_specs import IMPORT_CROPS
from tasks.warehouse.fingerprint import fingerprint_paths
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage, stage_fingerprint


@task(name="import-crops", cache_policy=NO_CACHE)
def import_crops_task(
    warehouse: WarehouseRoot, env_id: str, folder: Path, force: bool
) -> dict[str, Any]:
    inputs = {"dataset": fingerprint_paths([folder])}
    params = {"deblur": "none", "dataset": folder.resolve().name}
    fp = stage_fingerprint(IMPORT_CROPS, inputs, params, None)
    version = f"import-{fp[:12]}"
    values = {"env_id": env_id, "log_id": folder.resolve().name, "map_version": version}
    photos_seen: dict[str, int] = {}

    def compute(stage_fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        imported = import_crop_dataset(folder, env_id, stage_fp)
        photos_seen.update(merge_photos(warehouse, env_id, imported.photos))
        n_inst = len(imported.instance_names)
        return (
            {"crops": imported.crops, "photo_links": imported.links},
            {"instances": n_inst, "photos": imported.photos.num_rows},
        )

    outcome = run_stage(
        warehouse,
        IMPORT_CROPS,
        StageKey(env_id, None, values["log_id"]),
        inputs=inputs,
        params=params,
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return {
        "map_version": version,
        "cached": outcome.cached,
        "rows": outcome.n_rows,
        **outcome.detail,
        **({"photos_added": photos_seen["added"]} if photos_seen else {}),
    }
