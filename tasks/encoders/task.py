"""Prefect task: embed an environment's crops and photos with one model version."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.datasets import load_env_data
from tasks.encoders.embed import embed_images, embed_photos
from tasks.encoders.framing_stage import photo_framing
from tasks.encoders.versions import PRETRAINED, encoder_for
from tasks.frame_codec import DecodedImages
from tasks.stage_specs import EMBED
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage


@task(name="embed", cache_policy=NO_CACHE)
def embed_task(
    warehouse: WarehouseRoot,
    env_id: str,
    model_version: str,
    deblur: str,
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    data = load_env_data(warehouse, env_id, deblur)
    encoder = encoder_for(warehouse, env_id, model_version)
    values = {"env_id": env_id, "model_version": model_version, "map_version": data.map_version}
    framing = photo_framing(warehouse, data, force=force, progress=progress)
    photo_ids = data.photos["photo_id"].to_pylist()

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        photos = DecodedImages(data.photo_jpegs(photo_ids))
        model = encoder.load()
        if model_version == PRETRAINED and framing.reference_crops is not None:
            crop_vecs = framing.reference_crops  # the framing just embedded them so
        else:
            crop_vecs = embed_images(model, data.crop_images(), size=encoder.size,
                                     progress=progress)
        photo_vecs = embed_photos(model, photos, size=encoder.size,
                                  close_up=framing.mask(photo_ids), progress=progress)
        vecs = np.concatenate([crop_vecs, photo_vecs])
        ids = data.crops["crop_id"].to_pylist() + photo_ids
        n = len(ids)
        flat = pa.array(np.ascontiguousarray(vecs).reshape(-1), pa.float32())
        table = pa.table(
            {
                "robot_id": pa.nulls(n, pa.string()),
                "env_id": [env_id] * n,
                "model_version": [model_version] * n,
                "map_version": [data.map_version] * n,
                "item_kind": ["crop"] * len(crop_vecs) + ["photo"] * len(photos),
                "item_id": ids,
                "vector": pa.ListArray.from_arrays(
                    pa.array(np.arange(0, n + 1) * vecs.shape[1], pa.int32()), flat
                ),
                "fingerprint": [fp] * n,
            }
        )
        return {"embeddings": table}, {
            "crops": len(crop_vecs),
            "photos": len(photos),
            "dim": int(vecs.shape[1]),
        }

    outcome = run_stage(
        warehouse,
        EMBED,
        StageKey(env_id),
        inputs={**data.fingerprints(), "weights": encoder.weights_fp,
                "framing": framing.fingerprint},
        params={"size": encoder.size, "deblur": deblur},
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return outcome.summary(map_version=data.map_version)
