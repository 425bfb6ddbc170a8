"""Prefect task: write an environment's report and publish it as Prefect artifacts."""

from __future__ import annotations

import re
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from prefect import task
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE

from tasks.report.render import LATEST, Report, build_report, report_file
from tasks.report.sections import METRIC_HEADERS, metric_cells
from tasks.warehouse.location import WarehouseRoot, file_exists
from tasks.warehouse.stages import (
    StageKey,
    StageOutcome,
    StageSpec,
    last_run_fingerprint,
    record_stage_run,
    stage_fingerprint,
)

REPORT = StageSpec("report", ("tasks/report", "tasks/locate/calibration"), ())


def artifact_key(kind: str, env_id: str) -> str:
    """Prefect artifact keys allow lowercase letters, digits and dashes only."""
    slug = re.sub(r"[^a-z0-9-]+", "-", env_id.lower()).strip("-") or "env"
    return f"{kind}-{slug}"


def report_markdown(env_id: str, report: Report) -> str:
    path = report.path
    link = path.resolve().as_uri() if isinstance(path, Path) else path
    lines = [f"# bridgenav report: {env_id}", "",
             f"[HTML report]({link}) (`{path}`), "
             f"map version `{report.map_version or 'none'}`.", ""]
    if report.metrics:
        lines += ["| " + " | ".join(METRIC_HEADERS) + " |",
                  "|" + "---|" * len(METRIC_HEADERS)]
        lines += ["| " + " | ".join(metric_cells(r)) + " |" for r in report.metrics]
    else:
        lines.append("No evaluation runs yet.")
    return "\n".join(lines) + "\n"


@task(name="report", cache_policy=NO_CACHE)
def report_task(warehouse: WarehouseRoot, env_id: str, run_ids: list[str] | None = None,
                out: Path | None = None, ground_truth: Path | None = None,
                inputs: dict[str, str] | None = None) -> dict[str, Any]:
    """Write the report. With ``inputs`` (the fingerprints of what it shows), a report already
    written from the same inputs by the same code is kept instead of being drawn again."""
    started = time.time_ns()
    params = {"run_ids": run_ids, "out": out, "ground_truth": ground_truth}
    fp = stage_fingerprint(REPORT, inputs, params, None) if inputs is not None else None
    if inputs is not None and fp is not None:
        latest = out or report_file(warehouse, env_id, LATEST)
        if last_run_fingerprint(warehouse, env_id, REPORT.name) == fp and file_exists(latest):
            outcome = StageOutcome(REPORT.name, fp, cached=True)
            outcome.wall_s = (time.time_ns() - started) / 1e9
            record_stage_run(warehouse, StageKey(env_id), outcome, params, inputs, None,
                             started, partition={"env_id": env_id})
            return {"path": str(latest), "cached": True, "runs": run_ids or []}
    report = build_report(warehouse, env_id, run_ids, out, ground_truth)
    create_markdown_artifact(markdown=report_markdown(env_id, report),
                             key=artifact_key("report", env_id),
                             description=f"bridgenav report of {env_id}")
    create_table_artifact(table=[{**asdict(r), "label": r.label} for r in report.metrics],
                          key=artifact_key("metrics", env_id),
                          description=f"retrieval metrics of {env_id}")
    if inputs is not None and fp is not None:
        outcome = StageOutcome(REPORT.name, fp, cached=False, n_rows=len(report.metrics))
        outcome.wall_s = report.seconds
        record_stage_run(warehouse, StageKey(env_id), outcome, params, inputs, None, started,
                         partition={"env_id": env_id})
    return {"path": str(report.path), "cached": False, "map_version": report.map_version,
            "runs": [r.run_id for r in report.metrics], "seconds": round(report.seconds, 2)}
