"""The files that carry a training run to torchrun workers and its result back.

Both are torch.save archives of tensors and plain containers, read with weights_only=True, so
reading them unpickles no arbitrary objects. Both are written atomically (temp file, rename).
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from pathlib import Path
from typing import Any

import torch

from tasks.train.config import TrainConfig
from tasks.train.data import TrainData
from tasks.train.result import EpochLosses, TrainResult

INPUTS = "inputs.pt"
RESULT = "result.pt"


def _save(obj: dict[str, Any], path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _load(path: Path) -> dict[str, Any]:
    obj: dict[str, Any] = torch.load(path, weights_only=True)
    return obj


def save_inputs(workdir: Path, data: TrainData, config: TrainConfig, progress: bool) -> None:
    _save(
        {
            "crops": [torch.tensor(im) for im in data.crops],
            "crop_instances": list(data.crop_instances),
            "photos": [torch.tensor(im) for im in data.photos],
            "photo_instances": list(data.photo_instances),
            "config": config.model_dump_json(),
            "progress": progress,
        },
        workdir / INPUTS,
    )


def load_inputs(workdir: Path) -> tuple[TrainData, TrainConfig, bool]:
    raw = _load(workdir / INPUTS)
    data = TrainData(
        crops=[t.numpy() for t in raw["crops"]],
        crop_instances=raw["crop_instances"],
        photos=[t.numpy() for t in raw["photos"]],
        photo_instances=raw["photo_instances"],
    )
    return data, TrainConfig.model_validate_json(raw["config"]), bool(raw["progress"])


def save_result(workdir: Path, result: TrainResult) -> None:
    fields = {f.name: getattr(result, f.name) for f in dataclasses.fields(result)}
    fields["curve"] = [dataclasses.asdict(e) for e in result.curve]
    fields["config"] = result.config.model_dump_json()
    _save(fields, workdir / RESULT)


def load_result(workdir: Path) -> TrainResult:
    fields = _load(workdir / RESULT)
    fields["curve"] = [EpochLosses(**e) for e in fields["curve"]]
    fields["config"] = TrainConfig.model_validate_json(fields["config"])
    return TrainResult(**fields)
