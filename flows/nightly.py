"""Flow ``nightly``: every stage for every log of a folder, each one cached on its inputs.

New or changed logs go raw -> crops; each environment's map is rebuilt when any of its logs
changed; encoders retrain when crops or photos changed; embeddings and evaluations follow.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path
from typing import Any

from prefect import flow

from flows.run import run_flow
from tasks.encoders.task import embed_task
from tasks.encoders.versions import PRETRAINED
from tasks.evaluate.task import evaluate_task
from tasks.logs.discover import discover_logs
from tasks.photos.link_task import link_photos_task
from tasks.photos.task import photos_add_task
from tasks.report.task import report_task
from tasks.train.task import train_task
from tasks.warehouse.catalog import refresh_catalog

SIFT_KEYPOINTS = 300


def _write_summary(warehouse: Path, summary: dict[str, Any]) -> Path:
    out = warehouse / "runs" / f"nightly-{time.strftime('%Y%m%dT%H%M%S')}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True, default=str))
    os.replace(tmp, out)
    return out


@flow(name="nightly")
def nightly_flow(
    warehouse: Path,
    logs_dir: Path,
    photos_dir: Path | None = None,
    ground_truth: Path | None = None,
    links_csv: Path | None = None,
    robot_id: str | None = None,
    env_id: str | None = None,
    train_methods: tuple[str, ...] = ("crossia",),
    shots: int | None = None,
    evaluate_methods: tuple[str, ...] = ("sift", "pretrained", "crossia"),
    deblur: str = "none",
    force_from: str | None = None,
    sift_keypoints: int = SIFT_KEYPOINTS,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    started = time.time()
    logs = discover_logs(logs_dir, robot_id, env_id)
    if not logs:
        raise FileNotFoundError(f"no robot logs found in {logs_dir}")
    summary: dict[str, Any] = {"logs": [str(e.path) for e in logs], "envs": {}}
    try:
        summary["run"] = run_flow(
            warehouse=warehouse,
            logs=logs,
            deblur=deblur,
            force_from=force_from,
            seed=seed,
            progress=progress,
        )
        for env in sorted({e.env_id for e in logs}):
            summary["envs"][env] = _learn_env(
                warehouse,
                env,
                photos_dir,
                ground_truth,
                links_csv,
                train_methods,
                shots,
                evaluate_methods,
                deblur,
                force_from,
                sift_keypoints,
                seed,
                progress,
            )
    finally:
        refresh_catalog(warehouse)
    summary["wall_s"] = round(time.time() - started, 1)
    summary["summary_file"] = str(_write_summary(warehouse, summary))
    return summary


def _learn_env(
    warehouse: Path,
    env: str,
    photos_dir: Path | None,
    ground_truth: Path | None,
    links_csv: Path | None,
    train_methods: tuple[str, ...],
    shots: int | None,
    evaluate_methods: tuple[str, ...],
    deblur: str,
    force_from: str | None,
    sift_keypoints: int,
    seed: int,
    progress: bool,
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if photos_dir is not None:
        out["photos"] = photos_add_task(warehouse, env, photos_dir)
    out["links"] = link_photos_task(warehouse, env, deblur, ground_truth, links_csv)
    if not out["links"]["linked"]:
        out["skipped"] = "no photographed object is linked to a map instance yet"
        return out
    force = force_from in ("train", "embed", "evaluate")
    models = {
        m: train_task(warehouse, env, m, shots, deblur, {}, seed, progress) for m in train_methods
    }
    out["models"] = models
    evals = []
    for method in evaluate_methods:
        if method == "sift":
            evals.append(
                evaluate_task(
                    warehouse, env, "sift", None, None, deblur, sift_keypoints, force, progress
                )
            )
            continue
        trained = models.get(method, {})
        version = PRETRAINED if method == "pretrained" else trained["model_version"]
        embed_task(warehouse, env, version, deblur, force, progress)
        evals.append(
            evaluate_task(
                warehouse,
                env,
                method,
                version,
                trained.get("shots"),
                deblur,
                sift_keypoints,
                force,
                progress,
            )
        )
    out["evaluations"] = evals
    out["report"] = report_task(
        warehouse, env, [e["run_id"] for e in evals], ground_truth=ground_truth
    )
    return out
