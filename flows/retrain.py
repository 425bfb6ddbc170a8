"""Flow ``retrain-on-new-photos``: a cheap check, run often; retrains only when photos changed."""

from __future__ import annotations

import json
from typing import Any

from prefect import flow

from tasks.datasets import current_map_version, linked_photos_fingerprint
from tasks.encoders.task import embed_task
from tasks.evaluate.task import evaluate_task
from tasks.models_query import newest_models
from tasks.train.task import train_task
from tasks.warehouse.catalog import refresh_catalog
from tasks.warehouse.location import WarehouseRoot, state_dir
from tasks.warehouse.lock import writer_lock
from tasks.warehouse.store import read_table


def photos_changed(
    root: WarehouseRoot, env_id: str, method: str = "crossia", deblur: str = "none"
) -> bool:
    """True when the linked objects' photos differ from those the newest model trained on."""
    map_version = current_map_version(root, env_id, deblur)
    newest = newest_models(root, env_id, map_version).get(method)
    if newest is None:
        return True
    used = json.loads(str(newest["input_fingerprints_json"])).get("photos")
    return bool(used != linked_photos_fingerprint(root, env_id, map_version))


def environments(root: WarehouseRoot) -> list[str]:
    envs = read_table(root, "photos", columns=["env_id"])["env_id"].unique().to_pylist()
    return sorted(str(e) for e in envs)


@flow(name="retrain-on-new-photos")
def retrain_flow(
    warehouse: WarehouseRoot,
    env_ids: list[str] | None = None,
    method: str = "crossia",
    shots: int | None = None,
    train_overrides: dict[str, Any] | None = None,
    deblur: str = "none",
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """For each environment whose photos changed: train, embed, evaluate. Quiet otherwise."""
    out: dict[str, Any] = {}
    with writer_lock(state_dir(warehouse)):
        try:
            for env in env_ids or environments(warehouse):
                if not photos_changed(warehouse, env, method, deblur):
                    out[env] = {"retrained": False}
                    continue
                model = train_task(
                    warehouse, env, method, shots, deblur, train_overrides or {}, seed, progress
                )
                embed_task(warehouse, env, model["model_version"], deblur, False, progress)
                ev = evaluate_task(
                    warehouse,
                    env,
                    method,
                    model["model_version"],
                    model["shots"],
                    deblur,
                    0,
                    False,
                    progress,
                )
                out[env] = {"retrained": True, "model": model, "evaluation": ev}
        finally:
            refresh_catalog(warehouse)
    return out
