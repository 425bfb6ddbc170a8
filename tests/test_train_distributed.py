"""Training in several processes: the train task forced to 2 processes (`bridgenav train
--nproc 2`) runs two torchrun workers (gloo on CPU), registers rank 0's model, and learns what a
single process learns from the same global batches; the sharding rule and the process-count
choice on their own."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch
from PIL import Image
from typer.testing import CliRunner

from flows.cli import app
from tasks.datasets import load_env_data
from tasks.encoders import build_encoder
from tasks.import_crops.task import import_crops_task
from tasks.registry import find_model, load_weights
from tasks.train import TrainConfig, train_encoder
from tasks.train.distributed import process_count
from tasks.train.sharding import shard
from tasks.train.task import SCRATCH, train_data, train_task
from tasks.warehouse.location import state_dir

ENV = "ddp"
COLOURS = ((220, 40, 40), (40, 170, 60), (50, 80, 220))
N_OBJECTS = 12  # 4 shapes x 3 colours
# 4 robot crops per object less one: 47 crops, so an epoch's global batches hold 32 and 15
# pairs, the second split 7 / 8 between the two ranks.
CROPS_PER_OBJECT = 4


def _toy_image(obj: int, robot: bool, rng: np.random.Generator) -> np.ndarray:
    """A coloured disc, square, triangle or bar (as in test_train); robot views are darker,
    blurred and noisy."""
    img = np.full((64, 64, 3), rng.integers(150, 240, 3), np.uint8)
    r = int(64 * rng.uniform(0.25, 0.38))
    cx, cy = (32 + int(rng.integers(-4, 5)) for _ in range(2))
    colour, kind = COLOURS[obj // 4], obj % 4
    if kind == 0:
        cv2.circle(img, (cx, cy), r, colour, -1)
    elif kind == 1:
        cv2.rectangle(img, (cx - r, cy - r), (cx + r, cy + r), colour, -1)
    elif kind == 2:
        cv2.fillPoly(img, [np.array([[cx, cy - r], [cx - r, cy + r], [cx + r, cy + r]])], colour)
    else:
        cv2.rectangle(img, (cx - r, cy - r // 3), (cx + r, cy + r // 3), colour, -1)
    if not robot:
        return img
    x = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 3.0) * rng.uniform(0.3, 0.5)
    out: np.ndarray = np.clip(x + rng.normal(0, 12, x.shape), 0, 255).astype(np.uint8)
    return out


def _crop_dataset(root: Path) -> Path:
    rng = np.random.default_rng(0)
    for obj in range(N_OBJECTS):
        n_crops = CROPS_PER_OBJECT - (obj == 0)
        for kind, n in (("robot", n_crops), ("photos/train", 2), ("photos/query", 1)):
            folder = root / kind / f"object{obj}"
            folder.mkdir(parents=True)
            for i in range(n):
                Image.fromarray(_toy_image(obj, kind == "robot", rng)).save(folder / f"{i}.png")
    return root


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    """Like each torchrun worker (OMP_NUM_THREADS=1); two threads also spin-wait on 2 cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def warehouse(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("ddp")
    root = base / "warehouse"
    import_crops_task.fn(root, ENV, _crop_dataset(base / "toy-crops"), False)
    return root


@pytest.fixture(scope="module")
def two_process_run(warehouse: Path) -> dict[str, Any]:
    """What `bridgenav train --method crossia_dann --epochs 1 --input-size 32 --nproc 2` runs
    (without starting Prefect's server for it)."""
    # float32 cache: bfloat16 rounding depends on how each rank's batches fall, which would
    # hide the float-rounding agreement with one process that the test below checks. Crop
    # anchors only: with photo anchors (119 pairs an epoch) the two runs measured 5e-3 (CrossIA)
    # and 1e-2 (with DANN) of the weights' movement apart, near the 5e-2 of a sharding bug, while
    # one step of them agrees to within 8e-6 of each encoder weight tensor's norm
    overrides = {
        "epochs": 1,
        "input_size": 32,
        "cache_precision": "float32",
        "photo_anchors": False,
    }
    return train_task.fn(warehouse, ENV, "crossia_dann", None, "none", overrides, 0, False, 2)


def test_two_process_training_registers_rank_zero_model(
    warehouse: Path, two_process_run: dict[str, Any]
) -> None:
    assert two_process_run["processes"] == 2 and not two_process_run["cached"]
    row = find_model(warehouse, ENV, two_process_run["model_version"])
    assert row is not None and row["method"] == "crossia_dann"
    curve = json.loads(row["curve_json"])
    assert len(curve) == 1
    assert all(math.isfinite(curve[0][k]) for k in ("total", "sim", "ce", "domain"))
    assert list((state_dir(warehouse) / SCRATCH).iterdir()) == []  # the hand-off is gone


def test_two_processes_learn_what_one_process_learns(
    warehouse: Path, two_process_run: dict[str, Any]
) -> None:
    """DDP averages the ranks' gradients and BatchNorm normalises over the global batch, so the
    weights differ from a single-process run only by float rounding, which training carries on:
    5e-6 of what training moved them on a Xeon with AMX (in float64, 1e-14), 1.5e-3 on an
    AVX2-only EPYC (the heads' weights there up to 6e-5 apart, at magnitudes of 2e-2), while
    weighting the two ranks' mean losses equally, wrong for the 7 / 8 split, puts them 5e-2
    apart (Xeon). The bounds sit between."""
    version = two_process_run["model_version"]
    row = find_model(warehouse, ENV, version)
    assert row is not None
    hyper = json.loads(row["hyperparams_json"])
    config = TrainConfig.model_validate(
        {k: v for k, v in hyper.items() if k in TrainConfig.model_fields}
        | {"shots": two_process_run["shots"]}
    )
    data = train_data(load_env_data(warehouse, ENV), None, with_photos=True)
    assert len(data.crops) == N_OBJECTS * CROPS_PER_OBJECT - 1
    reference = train_encoder(data, config)
    single = reference.state_dict
    ddp = load_weights(warehouse, ENV, version)
    assert ddp.keys() == single.keys()

    initial = build_encoder(config.backbone)
    start_state = initial.state_dict()
    params = {k: start_state[k] for k, _ in initial.named_parameters()}
    stats = {k: v for k, v in start_state.items() if ".running_" in k}
    for start in (params, stats):
        moved = torch.stack([(single[f"encoder.{k}"] - v).norm() for k, v in start.items()])
        apart = torch.stack([(single[f"encoder.{k}"] - ddp[f"encoder.{k}"]).norm() for k in start])
        assert moved.norm() > 0.1
        assert apart.norm() < 1e-2 * moved.norm(), (apart.norm(), moved.norm())
    for k, v in single.items():
        if not k.startswith("encoder."):
            torch.testing.assert_close(ddp[k], v, rtol=1e-3, atol=1e-4, msg=k)
    curve = json.loads(row["curve_json"])
    assert curve[0]["total"] == pytest.approx(reference.curve[0].total, rel=1e-5)


def test_train_command_takes_a_process_count(tmp_path: Path) -> None:
    runner = CliRunner()
    assert "--nproc" in runner.invoke(app, ["train", "--help"]).output
    refused = runner.invoke(app, ["--warehouse", str(tmp_path), "train", "--nproc", "0"])
    assert refused.exit_code == 2 and "nproc" in refused.output


@pytest.mark.parametrize("world", [1, 2, 3, 4])
def test_shards_weigh_every_row_of_a_global_batch_once(world: int) -> None:
    """Each rank's mean loss times its weight, averaged over ranks as DDP does: every row of
    the global batch counts 1 / n, as in one process; slices are disjoint unless the batch has
    fewer rows than ranks, when every rank holds all of it."""
    for n in range(2, 12):
        weights = np.zeros(n)
        parts = [shard(n, r, world) for r in range(world)]
        for part in parts:
            rows = range(n)[part.rows]
            weights[part.rows] += part.loss_weight / (world * len(rows))
        np.testing.assert_allclose(weights, 1 / n)
        assert sum(p.share for p in parts) == pytest.approx(1.0)
        covered = [i for p in parts for i in range(n)[p.rows]]
        if n >= world:
            assert sorted(covered) == list(range(n))
            assert all(p.synced for p in parts) == (world > 1)
        else:
            assert all(p.rows == slice(0, n) and not p.synced for p in parts)


def test_process_count(monkeypatch: pytest.MonkeyPatch) -> None:
    assert process_count(3, "cpu") == 3
    with pytest.raises(ValueError, match="at least 1"):
        process_count(0, "cpu")
    if torch.cuda.device_count() < 2:
        assert process_count(None, "auto") == 1
    monkeypatch.setenv("RANK", "0")
    monkeypatch.setenv("WORLD_SIZE", "2")
    assert process_count(None, "auto") == 1  # a torchrun worker never launches again
