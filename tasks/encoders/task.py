"""Prefect task: embed an environment's crops and photos with one model version."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.datasets import load_env_data
from tasks.encoders.base import Encoder
from tasks.encoders.build import build_encoder, lite0_weights_path, load_trained_encoder
from tasks.encoders.embed import embed_images
from tasks.frame_codec import decode_rgb
from tasks.registry import find_model
from tasks.stage_specs import EMBED
from tasks.train.config import EVAL_RESIZE_RATIO
from tasks.warehouse.fingerprint import fingerprint_file
from tasks.warehouse.stages import StageKey, run_stage
from tasks.warehouse.store import read_partition

#: The ImageNet EfficientNet-Lite0 from the weights wheel, without fine-tuning.
PRETRAINED = "pretrained"
PRETRAINED_SIZE = 224


def encoder_for(warehouse: Path, env_id: str, model_version: str) -> tuple[Encoder, int, str]:
    """(encoder, eval input size, fingerprint of its weights)."""
    if model_version == PRETRAINED:
        path = lite0_weights_path()
        return build_encoder("efficientnet_lite0"), PRETRAINED_SIZE, fingerprint_file(path)
    row = find_model(warehouse, env_id, model_version)
    if row is None:
        raise FileNotFoundError(f"no model {model_version!r} in environment {env_id!r}")
    size = round(int(_hyper(row, "input_size", 128)) / EVAL_RESIZE_RATIO)
    return load_trained_encoder(warehouse / row["weights_path"]), size, model_version


def _hyper(row: dict[str, Any], key: str, default: Any) -> Any:
    return json.loads(row["hyperparams_json"]).get(key, default)


@task(name="embed", cache_policy=NO_CACHE)
def embed_task(warehouse: Path, env_id: str, model_version: str, deblur: str,
               force: bool, progress: bool) -> dict[str, Any]:
    data = load_env_data(warehouse, env_id, deblur)
    encoder, size, weights_fp = encoder_for(warehouse, env_id, model_version)
    values = {"env_id": env_id, "model_version": model_version, "map_version": data.map_version}

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        crops = [decode_rgb(b) for b in data.crops["jpeg"].to_pylist()]
        photos = [decode_rgb(b) for b in data.photos["image_jpeg"].to_pylist()]
        vecs = embed_images(encoder, crops + photos, size=size, progress=progress)
        ids = data.crops["crop_id"].to_pylist() + data.photos["photo_id"].to_pylist()
        n = len(ids)
        flat = pa.array(np.ascontiguousarray(vecs).reshape(-1), pa.float32())
        table = pa.table({
            "robot_id": pa.nulls(n, pa.string()), "env_id": [env_id] * n,
            "model_version": [model_version] * n, "map_version": [data.map_version] * n,
            "item_kind": ["crop"] * len(crops) + ["photo"] * len(photos), "item_id": ids,
            "vector": pa.ListArray.from_arrays(
                pa.array(np.arange(0, n + 1) * vecs.shape[1], pa.int32()), flat),
            "fingerprint": [fp] * n,
        })
        return {"embeddings": table}, {"crops": len(crops), "photos": len(photos), "dim":
                                       int(vecs.shape[1])}

    outcome = run_stage(warehouse, EMBED, StageKey(env_id), inputs={**data.fingerprints(),
                        "weights": weights_fp}, params={"size": size, "deblur": deblur},
                        seed=None, compute=compute, force=force, partition=values)
    return {"fingerprint": outcome.fingerprint, "cached": outcome.cached,
            "map_version": data.map_version, "rows": outcome.n_rows, **outcome.detail}


def read_embeddings(warehouse: Path, env_id: str, model_version: str, map_version: str
                    ) -> dict[str, np.ndarray]:
    """item_id -> unit vector for one model and map."""
    t = read_partition(warehouse, "embeddings", {"env_id": env_id, "model_version": model_version,
                                                 "map_version": map_version})
    if t.num_rows == 0:
        raise FileNotFoundError(f"no embeddings of {model_version} for map {map_version}; "
                                "run `bridgenav embed` first")
    dim = len(t["vector"][0].as_py())
    flat = t["vector"].combine_chunks().flatten().to_numpy().reshape(-1, dim)
    return dict(zip(t["item_id"].to_pylist(), flat, strict=True))
