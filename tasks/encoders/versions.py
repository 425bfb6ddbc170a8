"""Model versions as encoders: the pretrained baseline or a registered fine-tuned model."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tasks.encoders.base import Encoder
from tasks.encoders.build import build_encoder, lite0_weights_path, load_trained_encoder
from tasks.encoders.preprocess import EVAL_RESIZE_RATIO
from tasks.registry import find_model
from tasks.warehouse.fingerprint import fingerprint_file
from tasks.warehouse.location import WarehouseRoot, warehouse_file
from tasks.warehouse.store import partition_fingerprint, read_partition

#: The ImageNet EfficientNet-Lite0 from the weights wheel, without fine-tuning.
PRETRAINED = "pretrained"
PRETRAINED_SIZE = 224


@dataclass(frozen=True)
class EncoderRef:
    """A model version's encoder, loaded only when asked for: cache checks need its size and
    weights fingerprint, not its weights."""

    model_version: str
    size: int  # eval input side, px
    weights_fp: str
    load: Callable[[], Encoder]


def encoder_for(warehouse: WarehouseRoot, env_id: str, model_version: str) -> EncoderRef:
    if model_version == PRETRAINED:
        path = lite0_weights_path()
        return EncoderRef(model_version, PRETRAINED_SIZE, fingerprint_file(path),
                          lambda: build_encoder("efficientnet_lite0"))
    row = find_model(warehouse, env_id, model_version)
    if row is None:
        raise FileNotFoundError(f"no model {model_version!r} in environment {env_id!r}")
    size = round(int(_hyper(row, "input_size", 128)) / EVAL_RESIZE_RATIO)
    weights = warehouse_file(warehouse, row["weights_path"])
    return EncoderRef(model_version, size, model_version, lambda: load_trained_encoder(weights))


def _hyper(row: dict[str, Any], key: str, default: Any) -> Any:
    return json.loads(row["hyperparams_json"]).get(key, default)


def embeddings_fingerprint(
    warehouse: WarehouseRoot, env_id: str, model_version: str, map_version: str
) -> str:
    """The fingerprint of one model's embeddings of a map (it changes when embedding does,
    e.g. with the embedding code, while a model version, "pretrained" above all, may not)."""
    values = {"env_id": env_id, "model_version": model_version, "map_version": map_version}
    fp = partition_fingerprint(warehouse, "embeddings", values)
    if fp is None:
        raise _no_embeddings(model_version, map_version)
    return fp


def _no_embeddings(model_version: str, map_version: str) -> FileNotFoundError:
    return FileNotFoundError(
        f"no embeddings of {model_version} for map {map_version}; run `bridgenav embed` first"
    )


def read_embeddings(
    warehouse: WarehouseRoot, env_id: str, model_version: str, map_version: str
) -> dict[str, np.ndarray]:
    """item_id -> unit vector for one model and map."""
    t = read_partition(
        warehouse,
        "embeddings",
        {"env_id": env_id, "model_version": model_version, "map_version": map_version},
    )
    if t.num_rows == 0:
        raise _no_embeddings(model_version, map_version)
    dim = len(t["vector"][0].as_py())
    flat = t["vector"].combine_chunks().flatten().to_numpy().reshape(-1, dim)
    return dict(zip(t["item_id"].to_pylist(), flat, strict=True))
