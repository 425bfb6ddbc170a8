"""Flows for photos, imported crops, training, embedding and evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow

from tasks.datasets import current_map_version
from tasks.encoders.task import embed_task
from tasks.encoders.versions import PRETRAINED
from tasks.evaluate.task import evaluate_task
from tasks.import_crops.task import import_crops_task
from tasks.locate.task import locate_task
from tasks.models_query import newest_models
from tasks.photos.task import photos_add_task
from tasks.train.task import train_task
from tasks.warehouse.catalog import refresh_catalog
from tasks.warehouse.location import WarehouseRoot

SIFT_KEYPOINTS = 300


@flow(name="photos")
def photos_flow(warehouse: WarehouseRoot, env_id: str, folder: Path) -> dict[str, Any]:
    try:
        return photos_add_task(warehouse, env_id, folder)
    finally:
        refresh_catalog(warehouse)


@flow(name="import-crops")
def import_crops_flow(
    warehouse: WarehouseRoot, env_id: str, folder: Path, force: bool = False
) -> dict[str, Any]:
    try:
        return import_crops_task(warehouse, env_id, folder, force)
    finally:
        refresh_catalog(warehouse)


@flow(name="train")
def train_flow(
    warehouse: WarehouseRoot,
    env_id: str,
    method: str = "crossia",
    shots: int | None = None,
    deblur: str = "none",
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
    progress: bool = True,
    nproc: int | None = None,
) -> dict[str, Any]:
    try:
        return train_task(
            warehouse, env_id, method, shots, deblur, overrides or {}, seed, progress, nproc
        )
    finally:
        refresh_catalog(warehouse)


@flow(name="embed")
def embed_flow(
    warehouse: WarehouseRoot,
    env_id: str,
    model_version: str = PRETRAINED,
    deblur: str = "none",
    force: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    try:
        return embed_task(warehouse, env_id, model_version, deblur, force, progress)
    finally:
        refresh_catalog(warehouse)


@flow(name="evaluate")
def evaluate_flow(
    warehouse: WarehouseRoot,
    env_id: str,
    deblur: str = "none",
    methods: tuple[str, ...] = ("sift", "pretrained", "simview", "crossia", "crossia_dann"),
    sift_keypoints: int = SIFT_KEYPOINTS,
    force: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """SIFT matching, the pretrained encoder and the newest model of each trained method."""
    results = []
    try:
        map_version = current_map_version(warehouse, env_id, deblur)
        trained = newest_models(warehouse, env_id, map_version)
        for method in methods:
            if method == "sift":
                results.append(
                    evaluate_task(
                        warehouse,
                        env_id,
                        "sift",
                        None,
                        None,
                        deblur,
                        sift_keypoints,
                        force,
                        progress,
                    )
                )
                continue
            if method == "pretrained":
                version, shots = PRETRAINED, None
            elif method in trained:
                row = trained[method]
                version, shots = str(row["model_version"]), row["shots"]
            else:
                results.append({"method": method, "skipped": "no model trained on this map"})
                continue
            embed_task(warehouse, env_id, version, deblur, False, progress)
            results.append(
                evaluate_task(
                    warehouse,
                    env_id,
                    method,
                    version,
                    shots if isinstance(shots, int) else None,
                    deblur,
                    sift_keypoints,
                    force,
                    progress,
                )
            )
    finally:
        refresh_catalog(warehouse)
    return results


@flow(name="locate")
def locate_flow(
    warehouse: WarehouseRoot,
    env_id: str,
    photo: Path,
    model_version: str | None = None,
    deblur: str = "none",
    top_k: int = 5,
) -> dict[str, Any]:
    """Best instances for a query photo and a navigation goal, or "not in the map"."""
    return locate_task(warehouse, env_id, photo, model_version, deblur, top_k)
