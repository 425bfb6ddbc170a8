"""Read weight files and split them into backbone / ImageNet head / SimSiam heads.

Formats recognised, by their keys:
- EfficientNet-Lite0 wheel (lukemelas names): `_conv_stem.*` ... `_fc.*` (the ImageNet classifier);
- torchvision ResNet: `conv1.*` ... `layer4.*`, `fc.*` (the ImageNet classifier);
- official SimSiam: `module.encoder.*` (backbone), `module.encoder.fc.*` (projector),
  `module.predictor.*` (predictor), optionally wrapped in {"state_dict": ...};
- bridgenav's trained encoders: `encoder.*`, `projector.*`, `predictor.*`, plus training-only
  heads (`classifier.*`, `domain_head.*`) that retrieval does not need.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from tasks.encoders.base import BackboneName
from tasks.warehouse.location import WarehouseFile, read_bytes

StateDict = dict[str, torch.Tensor]

TRAINED_PREFIXES = ("encoder.", "projector.", "predictor.", "classifier.", "domain_head.")


class CheckpointError(ValueError):
    """A weight file does not fit the network it is loaded into."""


@dataclass(frozen=True)
class CheckpointParts:
    backbone: StateDict
    imagenet_head: StateDict | None = None
    projector: StateDict | None = None
    predictor: StateDict | None = None


def read_state_dict(path: WarehouseFile) -> StateDict:
    """The named tensors of a weights file (a local path or a remote warehouse's URL)."""
    source = path if isinstance(path, Path) else io.BytesIO(read_bytes(path))
    try:
        raw = torch.load(source, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:  # torch's own message suggests weights_only=False
        raise CheckpointError(
            f"{path}: refused, it holds objects other than tensors, which unpickling could use "
            f"to run code ({_unpickler_reason(exc)}); only plain weights files are loaded"
        ) from exc
    if isinstance(raw, Mapping) and "state_dict" in raw:
        raw = raw["state_dict"]
    if not isinstance(raw, Mapping) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in raw.items()
    ):
        raise CheckpointError(f"{path}: not a state dict of named tensors")
    return dict(raw)


def _unpickler_reason(exc: Exception) -> str:
    """'Unsupported global: GLOBAL exec ...' out of torch's long weights_only message."""
    marker, text = "WeightsUnpickler error:", str(exc)
    if marker not in text:
        return type(exc).__name__
    tail = text.split(marker, 1)[1].split("Check the documentation")[0]
    return " ".join(tail.split()).split(". ")[0]


def _take(sd: StateDict, prefix: str) -> StateDict:
    return {k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)}


def split_checkpoint(sd: StateDict, source: str = "checkpoint") -> CheckpointParts:
    if any(k.startswith("encoder.") for k in sd):
        stray = sorted(k for k in sd if not k.startswith(TRAINED_PREFIXES))
        if stray:
            raise CheckpointError(f"{source}: unexpected keys {_short(stray)}")
        return CheckpointParts(
            backbone=_take(sd, "encoder."),
            projector=_take(sd, "projector.") or None,
            predictor=_take(sd, "predictor.") or None,
        )
    if any(k.startswith("module.encoder.") for k in sd):
        stray = sorted(k for k in sd if not k.startswith(("module.encoder.", "module.predictor.")))
        if stray:
            raise CheckpointError(
                f"{source}: unexpected keys in SimSiam checkpoint {_short(stray)}"
            )
        encoder = _take(sd, "module.encoder.")
        return CheckpointParts(
            backbone={k: v for k, v in encoder.items() if not k.startswith("fc.")},
            projector=_take(encoder, "fc.") or None,
            predictor=_take(sd, "module.predictor.") or None,
        )
    head_prefix = "_fc." if "_conv_stem.weight" in sd else "fc."
    return CheckpointParts(
        backbone={k: v for k, v in sd.items() if not k.startswith(head_prefix)},
        imagenet_head=_take(sd, head_prefix) or None,
    )


def detect_backbone(backbone_sd: StateDict, source: str = "checkpoint") -> BackboneName:
    if "_conv_stem.weight" in backbone_sd:
        return "efficientnet_lite0"
    if "layer4.0.conv3.weight" in backbone_sd:
        return "resnet50"
    if "layer4.0.conv2.weight" in backbone_sd:
        return "resnet18"
    raise CheckpointError(f"{source}: keys match none of the known backbones")


def _short(keys: list[str], limit: int = 8) -> str:
    shown = ", ".join(keys[:limit])
    return f"[{shown}{f', ... ({len(keys)} in all)' if len(keys) > limit else ''}]"


def load_strict(module: nn.Module, sd: StateDict, source: str) -> None:
    """load_state_dict(strict=True) whose error names every mismatching key and shape."""
    own = module.state_dict()
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    shapes = sorted(
        f"{k} {tuple(sd[k].shape)} vs {tuple(own[k].shape)}"
        for k in set(own) & set(sd)
        if sd[k].shape != own[k].shape
    )
    problems = []
    if missing:
        problems.append(f"missing keys {_short(missing)}")
    if unexpected:
        problems.append(f"unexpected keys {_short(unexpected)}")
    if shapes:
        problems.append(f"shape mismatches {_short(shapes)}")
    if problems:
        raise CheckpointError(
            f"{source} does not fit {type(module).__name__}: " + "; ".join(problems)
        )
    module.load_state_dict(sd, strict=True)
