"""Flow ``benchmark``: the paper's Tables I and II on the demo world (640 queries)."""

from __future__ import annotations

import json
import time
from typing import Any

from prefect import flow
from prefect.artifacts import create_markdown_artifact

from flows.demo import DEMO_ROBOT, demo_env_id, ensure_world, world_dir_for
from flows.run import run_flow
from tasks.benchmark.paper import PROTOCOL, benchmark_markdown
from tasks.encoders.task import embed_task
from tasks.encoders.versions import PRETRAINED
from tasks.evaluate.summary import results_rows
from tasks.evaluate.task import evaluate_task
from tasks.logs.discover import discover_logs
from tasks.photos.link_task import link_photos_task
from tasks.photos.task import photos_add_task
from tasks.report.task import report_task
from tasks.train.task import train_task
from tasks.warehouse.catalog import refresh_catalog
from tasks.warehouse.location import WarehouseRoot, warehouse_file, write_bytes_atomic


@flow(name="benchmark")
def benchmark_flow(
    warehouse: WarehouseRoot,
    seed: int = 0,
    small: bool = False,
    deblur_method: str = "classical",
    sift_keypoints: int = 300,
    progress: bool = True,
) -> dict[str, Any]:
    world = world_dir_for(warehouse, seed, small)
    world.parent.mkdir(parents=True, exist_ok=True)
    ensure_world(world, seed, small, None, progress)
    env_id = demo_env_id(world)
    logs = discover_logs(world, DEMO_ROBOT, env_id)
    rows: list[dict[str, Any]] = []
    try:
        photos_add_task(warehouse, env_id, world / "photos")
        for deblur in ("none", deblur_method):
            run_flow(warehouse=warehouse, logs=logs, deblur=deblur, seed=seed, progress=progress)
            link_photos_task(warehouse, env_id, deblur, world, None)
        for method, shots, deblurred in PROTOCOL:
            deblur = deblur_method if deblurred else "none"
            train_s = None
            if method in ("sift", "pretrained"):
                version = None if method == "sift" else PRETRAINED
            else:
                model = train_task(warehouse, env_id, method, shots, deblur, {}, seed, progress)
                version, shots = model["model_version"], model["shots"]
                train_s = model.get("wall_s")
            t0 = time.perf_counter()  # eval s: embedding and evaluation, after any training
            if version is not None:
                embed_task(warehouse, env_id, version, deblur, False, progress)
            ev = evaluate_task(
                warehouse, env_id, method, version, shots, deblur, sift_keypoints, False, progress
            )
            result = results_rows(warehouse, env_id, [ev["run_id"]])[0]
            rows.append(
                {
                    **result,
                    "deblurred": deblurred,
                    "train_s": train_s,
                    "eval_s": time.perf_counter() - t0,
                    "model_version": version,
                }
            )
    finally:
        refresh_catalog(warehouse)
    table = benchmark_markdown(rows, deblur_method)
    markdown = warehouse_file(warehouse, f"benchmarks/{env_id}/benchmark.md")
    write_bytes_atomic(
        markdown, f"# bridgenav benchmark (demo world, seed {seed})\n\n{table}\n".encode()
    )
    write_bytes_atomic(
        warehouse_file(warehouse, f"benchmarks/{env_id}/benchmark.json"),
        json.dumps(rows, indent=2, default=str).encode(),
    )
    report = report_task(warehouse, env_id, [r["run_id"] for r in rows], ground_truth=world)
    create_markdown_artifact(
        markdown=table, key="benchmark-demo", description="Paper Tables I and II on the demo world"
    )
    return {
        "table": table,
        "markdown": str(markdown),
        "report": report["path"],
        "rows": rows,
    }
