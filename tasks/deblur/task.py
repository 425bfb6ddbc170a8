"""Prefect tasks: train the environment's deblur network; deblur a log's frames."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE
from tqdm import tqdm

from tasks.deblur import DeblurConfig, blur_score, make_deblurrer, select_sharpest, train_deblur_net
from tasks.deblur.deblurrer import deblur_batch
from tasks.frame_codec import decode_rgb, encode_rgb_png, in_frame_order
from tasks.logs.manifest import LogEntry
from tasks.registry import ModelRecord, find_model, load_weights, register_model
from tasks.stage_specs import DEBLUR
from tasks.warehouse.fingerprint import fingerprint_json, source_fingerprint
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage
from tasks.warehouse.store import read_partition

SHARPEST_PER_LOG = 40


@task(name="train-deblur-net", cache_policy=NO_CACHE)
def train_deblur_task(
    warehouse: WarehouseRoot,
    env_id: str,
    logs: list[LogEntry],
    frames_fps: dict[str, str],
    seed: int,
    progress: bool,
) -> str:
    """The env's deblur model version, trained on the sharpest frames unless already registered."""
    version = (
        "deblur-"
        + fingerprint_json(
            {"frames": frames_fps, "seed": seed, "code": source_fingerprint("tasks/deblur")}
        )[:12]
    )
    if find_model(warehouse, env_id, version) is not None:
        return version
    sharp: list[np.ndarray] = []
    for entry in logs:
        frames = read_partition(warehouse, "frames", {"env_id": env_id, "log_id": entry.log_id})
        scores = [float(s) if s is not None else 0.0 for s in frames["blur_score"].to_pylist()]
        picked = select_sharpest(scores, SHARPEST_PER_LOG)
        rgb = frames.column("rgb").to_pylist()
        sharp += [decode_rgb(rgb[i]) for i in picked]
    result = train_deblur_net(sharp, seed=seed, progress=progress)
    register_model(
        warehouse,
        ModelRecord(
            env_id=env_id,
            model_version=version,
            method="deblur_net",
            shots=None,
            backbone="DeblurNet",
            hyperparams=result.config,
            seed=seed,
            input_fingerprints=frames_fps,
            curve=result.curve,
            wall_s=result.wall_s,
        ),
        result.state_dict,
    )
    return version


@task(name="deblur-log", cache_policy=NO_CACHE)
def deblur_task(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    frames_fp: str,
    method: str,
    model_version: str | None,
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    config = DeblurConfig(method=method)  # type: ignore[arg-type]
    values = {"env_id": entry.env_id, "log_id": entry.log_id, "deblur": method}
    state = (
        load_weights(warehouse, entry.env_id, model_version)
        if method == "learned" and model_version
        else None
    )

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        frames = in_frame_order(read_partition(warehouse, "frames", values))
        return {"deblurred": deblur_frames(frames, config, state, fp, progress)}, {}

    outcome = run_stage(
        warehouse,
        DEBLUR,
        StageKey(entry.env_id, entry.robot_id, entry.log_id),
        inputs={"frames": frames_fp, "model": model_version or ""},
        params=config.model_dump(mode="json"),
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return outcome.summary()


def deblur_frames(
    frames: pa.Table,
    config: DeblurConfig,
    state: Any,
    fingerprint: str,
    progress: bool,
    batch: int = 8,
) -> pa.Table:
    deblurrer = make_deblurrer(config, state)
    rgb = frames.column("rgb").to_pylist()
    out_png: list[bytes] = []
    scores: list[float] = []
    with ThreadPoolExecutor(max_workers=2) as pool:
        for start in tqdm(
            range(0, len(rgb), batch), disable=not progress, desc="deblur", unit="batch"
        ):
            imgs = list(pool.map(decode_rgb, rgb[start : start + batch]))
            sharp = deblur_batch(imgs, deblurrer)
            scores += [blur_score(s) for s in sharp]
            out_png += list(pool.map(encode_rgb_png, sharp))
    n = len(out_png)
    return pa.table(
        {
            "robot_id": frames["robot_id"],
            "env_id": frames["env_id"],
            "log_id": frames["log_id"],
            "deblur": [config.method] * n,
            "frame_idx": frames["frame_idx"],
            "rgb_format": ["png"] * n,
            "rgb": out_png,
            "blur_score": pa.array(scores, pa.float32()),
            "fingerprint": [fingerprint] * n,
        }
    )
