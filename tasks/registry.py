"""Model registry: weights files under ``<warehouse>/models/`` plus a ``models`` table row each.

The weights of a remote warehouse are written and read through its fsspec filesystem.
"""

from __future__ import annotations

import io
import json
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import torch

from tasks.warehouse.fingerprint import code_version
from tasks.warehouse.location import RemoteWarehouse, WarehouseRoot
from tasks.warehouse.store import read_table, safe_key, write_partition


@dataclass(frozen=True)
class ModelRecord:
    env_id: str
    model_version: str
    method: str
    shots: int | None
    backbone: str
    hyperparams: dict[str, Any]
    seed: int
    input_fingerprints: dict[str, str]
    curve: list[dict[str, float]] | list[float]
    wall_s: float
    fingerprint: str | None = None  # the training run's inputs; default: the version id


def weights_relpath(env_id: str, model_version: str) -> str:
    """Where a version's weights live below the warehouse root (what the registry row keeps)."""
    return f"models/{safe_key(env_id)}/{safe_key(model_version)}.pt"


def weights_path(root: Path, env_id: str, model_version: str) -> Path:
    return root / weights_relpath(env_id, model_version)


def register_model(
    root: WarehouseRoot, record: ModelRecord, state_dict: dict[str, torch.Tensor]
) -> Path | str:
    """Save the weights atomically, then add the registry row (whose file is the version's)."""
    rel = weights_relpath(record.env_id, record.model_version)
    if isinstance(root, RemoteWarehouse):
        buf = io.BytesIO()
        torch.save(state_dict, buf)
        root.put_bytes(root.path(rel), buf.getvalue())
        saved: Path | str = root.uri(rel)
    else:
        path = weights_path(root, record.env_id, record.model_version)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
        try:
            torch.save(state_dict, tmp)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        saved = path
    row = {
        "robot_id": pa.nulls(1, pa.string()),
        "env_id": [record.env_id],
        "model_version": [record.model_version],
        "method": [record.method],
        "shots": pa.array([record.shots], pa.int32()),
        "backbone": [record.backbone],
        "hyperparams_json": [json.dumps(record.hyperparams, sort_keys=True, default=str)],
        "seed": [record.seed],
        "input_fingerprints_json": [json.dumps(record.input_fingerprints, sort_keys=True)],
        "code_version": [code_version()],
        "curve_json": [json.dumps(record.curve)],
        "wall_s": [record.wall_s],
        "weights_path": [rel],
        "created_ns": [time.time_ns()],
        "fingerprint": [record.fingerprint or record.model_version],
    }
    write_partition(root, "models", pa.table(row), record.fingerprint or record.model_version)
    return saved


def find_model(root: WarehouseRoot, env_id: str, model_version: str) -> dict[str, Any] | None:
    models = read_table(root, "models")
    hit = models.filter(
        pc.and_(
            pc.equal(models["env_id"], env_id), pc.equal(models["model_version"], model_version)
        )
    )
    return hit.to_pylist()[0] if hit.num_rows else None


def load_weights(root: WarehouseRoot, env_id: str, model_version: str) -> dict[str, torch.Tensor]:
    """The version's state dict, loaded as plain tensors only (never arbitrary pickles)."""
    row = find_model(root, env_id, model_version)
    if row is None:
        raise FileNotFoundError(f"no model {model_version!r} in environment {env_id!r}")
    source = (
        io.BytesIO(root.fs.cat_file(root.path(row["weights_path"])))
        if isinstance(root, RemoteWarehouse)
        else root / row["weights_path"]
    )
    state = torch.load(source, map_location="cpu", weights_only=True)
    if not isinstance(state, dict):
        raise ValueError(f"model {model_version}: weights file does not hold a state dict")
    return state
