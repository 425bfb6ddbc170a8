"""Flow ``nightly``: every stage for every log of a folder, each one cached on its inputs.

New or changed logs go raw -> crops; each environment's map is rebuilt when any of its logs
changed; encoders retrain when crops or photos changed; embeddings and evaluations follow.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from prefect import flow

from flows.run import run_flow
from flows.runners import RunnerSpec, call_with_runner
from tasks.encoders.task import embed_task
from tasks.encoders.versions import PRETRAINED
from tasks.evaluate.task import evaluate_task
from tasks.locate.task import calibrate_locate_task
from tasks.logs.discover import discover_logs
from tasks.photos.link_task import link_photos_task
from tasks.photos.task import photos_add_task
from tasks.report.task import report_task
from tasks.train.task import train_task
from tasks.warehouse.catalog import refresh_catalog
from tasks.warehouse.location import (
    WarehouseFile,
    WarehouseRoot,
    state_dir,
    warehouse_file,
    write_bytes_atomic,
)
from tasks.warehouse.lock import writer_lock

SIFT_KEYPOINTS = 300


def _write_summary(warehouse: WarehouseRoot, summary: dict[str, Any]) -> WarehouseFile:
    out = warehouse_file(warehouse, f"runs/nightly-{time.strftime('%Y%m%dT%H%M%S')}.json")
    write_bytes_atomic(out, json.dumps(summary, indent=2, sort_keys=True, default=str).encode())
    return out


@flow(name="nightly")
def nightly_flow(
    warehouse: WarehouseRoot,
    logs_dir: Path,
    photos_dir: Path | None = None,
    ground_truth: Path | None = None,
    links_csv: Path | None = None,
    robot_id: str | None = None,
    env_id: str | None = None,
    train_methods: tuple[str, ...] = ("crossia",),
    shots: int | None = None,
    train_overrides: dict[str, Any] | None = None,
    evaluate_methods: tuple[str, ...] = ("sift", "pretrained", "crossia"),
    deblur: str = "none",
    force_from: str | None = None,
    sift_keypoints: int = SIFT_KEYPOINTS,
    seed: int = 0,
    progress: bool = True,
    runner: RunnerSpec | None = None,
    segment_chunks: int = 1,
) -> dict[str, Any]:
    """``runner`` executes the per-log stages of the run (default: one task at a time)."""
    started = time.time()
    logs = discover_logs(logs_dir, robot_id, env_id)
    if not logs:
        raise FileNotFoundError(f"no robot logs found in {logs_dir}")
    summary: dict[str, Any] = {"logs": [str(e.path) for e in logs], "envs": {}}
    with writer_lock(state_dir(warehouse)):
        try:
            summary["run"] = call_with_runner(
                run_flow,
                runner or RunnerSpec(),
                warehouse=warehouse,
                logs=logs,
                deblur=deblur,
                force_from=force_from,
                seed=seed,
                progress=progress,
                segment_chunks=segment_chunks,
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
                    train_overrides or {},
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
    warehouse: WarehouseRoot,
    env: str,
    photos_dir: Path | None,
    ground_truth: Path | None,
    links_csv: Path | None,
    train_methods: tuple[str, ...],
    shots: int | None,
    train_overrides: dict[str, Any],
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
        m: train_task(warehouse, env, m, shots, deblur, train_overrides, seed, progress)
        for m in train_methods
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
    out["locate_calibration"] = [
        calibrate_locate_task(warehouse, env, m["model_version"], deblur) for m in models.values()
    ]
    shown = {f"evaluate:{e['run_id']}": str(e["run_id"]) for e in evals}
    shown |= {f"calibration:{c['model_version']}": str(c.get("fingerprint", c.get("skipped")))
              for c in out["locate_calibration"]}
    out["report"] = report_task(
        warehouse, env, [e["run_id"] for e in evals], ground_truth=ground_truth, inputs=shown
    )
    return out
