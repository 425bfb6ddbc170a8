"""Prefect task: fine-tune an encoder on an environment's crops and photos; register it."""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Any, cast

import numpy as np
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.datasets import DataError, EnvData, load_env_data
from tasks.frame_codec import decode_rgb
from tasks.registry import ModelRecord, find_model, register_model
from tasks.stage_specs import TRAIN
from tasks.train import InstanceId, Method, TrainConfig, TrainData, TrainResult, train_encoder
from tasks.train.distributed import process_count, train_with_torchrun
from tasks.warehouse.location import WarehouseRoot, state_dir
from tasks.warehouse.stages import StageKey, StageOutcome, record_stage_run, stage_fingerprint


def train_data(data: EnvData, shots: int | None, with_photos: bool) -> TrainData:
    crops = [decode_rgb(b) for b in data.crops["jpeg"].to_pylist()]
    crop_ids = np.asarray(data.crops["instance_id"].to_numpy(), dtype=np.int64)
    photos_t = data.photo_split("train", shots)
    photos = (
        [decode_rgb(b) for b in data.photo_jpegs(photos_t["photo_id"].to_pylist())]
        if with_photos
        else []
    )
    photo_ids: list[InstanceId] = (
        [data.links[n] for n in photos_t["object_name"].to_pylist()] if with_photos else []
    )
    return TrainData(
        crops=crops, crop_instances=crop_ids.tolist(), photos=photos, photo_instances=photo_ids
    )


SCRATCH = ".scratch"


def train_model(
    warehouse: WarehouseRoot, data: TrainData, config: TrainConfig, nproc: int, progress: bool
) -> TrainResult:
    """In this process, or in `nproc` torchrun processes handing off through a scratch folder
    on this machine (in the warehouse's state folder)."""
    if nproc == 1:
        return train_encoder(data, config, progress=progress)
    return train_with_torchrun(data, config, nproc, state_dir(warehouse) / SCRATCH, progress)


def model_version_for(method: str, shots: int | None, fingerprint: str) -> str:
    return f"{method}-{shots if shots is not None else 'all'}shot-{fingerprint[:10]}"


@task(name="train-encoder", cache_policy=NO_CACHE)
def train_task(
    warehouse: WarehouseRoot,
    env_id: str,
    method: str,
    shots: int | None,
    deblur: str,
    overrides: dict[str, Any],
    seed: int,
    progress: bool,
    nproc: int | None = None,
) -> dict[str, Any]:
    """The model version for this data and config; trained only if not yet registered.

    `nproc` training processes (None: one per GPU when there are several, else this process);
    the count is not part of the version: it changes the weights only by float rounding."""
    started = time.time_ns()
    data = load_env_data(warehouse, env_id, deblur)
    if method != "simview" and data.photo_split("train").num_rows == 0:
        raise DataError(f"{method} needs training photos of linked objects; environment "
                        f"{env_id!r} has none (bridgenav photos add, then a run that links them)")
    per_object = data.photo_split("train", shots)["object_name"].value_counts().to_pylist()
    shots_used = max((int(c["counts"]) for c in per_object), default=0)
    config = TrainConfig(method=cast(Method, method), shots=shots_used, seed=seed, **overrides)
    params = {**config.model_dump(mode="json"), "shots": shots, "deblur": deblur}
    inputs = data.fingerprints()
    fp = stage_fingerprint(TRAIN, inputs, params, seed)
    version = model_version_for(method, shots, fp)
    cached = find_model(warehouse, env_id, version) is not None
    detail: dict[str, Any] = {
        "model_version": version,
        "map_version": data.map_version,
        "link_source": data.link_source,
        "shots": shots_used,
    }
    if not cached:
        processes = process_count(nproc, config.device)
        result = train_model(
            warehouse, train_data(data, shots, method != "simview"), config, processes, progress
        )
        register_model(
            warehouse,
            ModelRecord(
                env_id=env_id,
                model_version=version,
                method=method,
                shots=shots_used,  # photos per object actually used, as evaluations record
                backbone=config.backbone,
                # what "auto" settings resolved to on this machine
                hyperparams={
                    **params,
                    "resolved": {
                        "amp": result.amp,
                        "feature_cache_bf16": result.feature_cache_bf16,
                    },
                },
                seed=seed,
                input_fingerprints={**inputs, "map_version": data.map_version},
                curve=[asdict(e) for e in result.curve],
                wall_s=result.wall_s,
                fingerprint=fp,
            ),
            result.state_dict,
        )
        detail.update(
            wall_s=round(result.wall_s, 1), images_per_s=result.images_per_s, processes=processes
        )
    record_stage_run(
        warehouse,
        StageKey(env_id),
        StageOutcome("train", fp, cached, 1, 0, detail),
        params,
        inputs,
        seed,
        started,
        partition={"env_id": env_id, "model_version": version},
    )
    return {"cached": cached, **detail}
