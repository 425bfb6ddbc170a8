"""Prefect task: register a folder of user photos (train/<object>/, query/<object>/)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.photos.folder import photos_table, scan_photo_folder
from tasks.warehouse.fingerprint import fingerprint_json, fingerprint_paths
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, StageOutcome, last_run_fingerprint, record_stage_run
from tasks.warehouse.store import read_partition, write_partition


def merge_photos(root: WarehouseRoot, env_id: str, new: pa.Table) -> dict[str, int]:
    """Add photos to each object's partition; a photo already there (same bytes) is kept once.

    Each object's partition is rewritten atomically and fingerprinted by its sorted photo ids,
    so adding nothing changes nothing and adding one photo changes one object's fingerprint.
    """
    added = 0
    for name in sorted(set(new["object_name"].to_pylist())):
        values = {"env_id": env_id, "object_name": name}
        old = read_partition(root, "photos", values)
        incoming = new.filter(pc.equal(new["object_name"], name))
        have = set(old["photo_id"].to_pylist())
        fresh = incoming.filter(
            pc.invert(pc.is_in(incoming["photo_id"], pa.array(list(have), pa.string())))
        )
        if fresh.num_rows == 0:
            continue
        merged = pa.concat_tables([old, fresh]).sort_by("photo_id")
        fp = fingerprint_json(sorted(merged["photo_id"].to_pylist()))
        merged = merged.set_column(
            merged.schema.get_field_index("fingerprint"),
            "fingerprint",
            pa.array([fp] * merged.num_rows),
        )
        write_partition(root, "photos", merged, fp)
        added += fresh.num_rows
    return {"added": added, "seen": new.num_rows}


@task(name="add-photos", cache_policy=NO_CACHE)
def photos_add_task(warehouse: WarehouseRoot, env_id: str, folder: Path) -> dict[str, Any]:
    started = time.time_ns()
    folder_fp = fingerprint_paths([folder])
    if last_run_fingerprint(warehouse, env_id, "photos") == folder_fp:
        outcome = StageOutcome("photos", folder_fp, cached=True, detail={"added": 0})
    else:
        built = photos_table(scan_photo_folder(folder), env_id, fingerprint="", added_ns=started)
        counts = merge_photos(warehouse, env_id, built.table)
        detail = {**counts, "duplicates_in_folder": [str(p) for p in built.duplicates]}
        outcome = StageOutcome("photos", folder_fp, cached=False, n_rows=counts["added"],
                               detail=detail)
    outcome.wall_s = (time.time_ns() - started) / 1e9
    record_stage_run(warehouse, StageKey(env_id), outcome, {"folder": str(folder)},
                     {"folder": folder_fp}, None, started, partition={"env_id": env_id})
    return outcome.summary()
