"""A checkpoint whose unpickling would run code is refused by every weight loader, and nothing
runs: encoder / training weights, registered model versions, learned-deblur weights."""

from __future__ import annotations

import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch

from tasks.deblur import DeblurConfig
from tasks.deblur.config import LearnedConfig
from tasks.deblur.deblurrer import make_deblurrer
from tasks.encoders import CheckpointError, build_encoder, load_trained_encoder
from tasks.encoders.checkpoints import read_state_dict
from tasks.registry import ModelRecord, load_weights, register_model, weights_path


class _RunsCode:
    """Unpickles by calling exec: a stand-in for any payload an attacker would choose."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Callable[..., Any], tuple[str]]:
        return exec, (f"open({str(self.marker)!r}, 'w').write('ran')",)


def _malicious(tmp_path: Path, kind: str) -> tuple[Path, Path]:
    """(checkpoint, marker): a torch.save zip or a bare pickle that would create ``marker``."""
    marker = tmp_path / "ran.txt"
    payload = {"state_dict": {"conv1.weight": torch.zeros(1), "x": _RunsCode(marker)}}
    path = tmp_path / f"evil.{kind}"
    if kind == "pt":
        torch.save(payload, path)
    else:
        path.write_bytes(pickle.dumps(payload, protocol=2))
    return path, marker


@pytest.mark.parametrize("kind", ["pt", "pkl"])
def test_the_payload_is_live(tmp_path: Path, kind: str) -> None:
    """Unpickled the unsafe way the file does run code (so the refusals below mean something)."""
    path, marker = _malicious(tmp_path, kind)
    if kind == "pt":
        torch.load(path, weights_only=False)
    else:
        pickle.loads(path.read_bytes())
    assert marker.read_text() == "ran"


@pytest.mark.parametrize("kind", ["pt", "pkl"])
@pytest.mark.parametrize(
    "load",
    [read_state_dict, load_trained_encoder, lambda p: build_encoder("resnet18", p)],
    ids=["read_state_dict", "load_trained_encoder", "build_encoder"],
)
def test_encoder_weights_are_refused_with_the_file_named(
    tmp_path: Path, kind: str, load: Callable[[Path], object]
) -> None:
    path, marker = _malicious(tmp_path, kind)
    with pytest.raises(CheckpointError, match=rf"{path.name}: refused, it holds objects other"):
        load(path)
    assert not marker.exists()


def test_a_tampered_registered_model_is_refused(tmp_path: Path) -> None:
    wh = tmp_path / "wh"
    record = ModelRecord(env_id="home", model_version="crossia-1", method="crossia", shots=1,
                         backbone="efficientnet_lite0", hyperparams={}, seed=0,
                         input_fingerprints={}, curve=[], wall_s=0.0)
    register_model(wh, record, {"w": torch.ones(2)})
    assert torch.equal(load_weights(wh, "home", "crossia-1")["w"], torch.ones(2))
    evil, marker = _malicious(tmp_path, "pt")
    weights_path(wh, "home", "crossia-1").write_bytes(evil.read_bytes())
    with pytest.raises(pickle.UnpicklingError, match="Weights only load failed"):
        load_weights(wh, "home", "crossia-1")
    assert not marker.exists()


@pytest.mark.parametrize("kind", ["pt", "pkl"])
def test_learned_deblur_weights_are_refused(tmp_path: Path, kind: str) -> None:
    path, marker = _malicious(tmp_path, kind)
    config = DeblurConfig(method="learned", learned=LearnedConfig(weights_path=path, device="cpu"))
    with pytest.raises(pickle.UnpicklingError, match="Weights only load failed"):
        make_deblurrer(config)
    assert not marker.exists()
