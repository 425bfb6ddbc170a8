"""Prefect task: write an environment's report and publish it as Prefect artifacts."""

from __future__ import annotations

import re
from dataclasses import asdict
from pathlib import Path
from typing import Any

from prefect import task
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE

from tasks.report.render import Report, build_report
from tasks.report.sections import METRIC_HEADERS, metric_cells


def artifact_key(kind: str, env_id: str) -> str:
    """Prefect artifact keys allow lowercase letters, digits and dashes only."""
    slug = re.sub(r"[^a-z0-9-]+", "-", env_id.lower()).strip("-") or "env"
    return f"{kind}-{slug}"


def report_markdown(env_id: str, report: Report) -> str:
    lines = [f"# bridgenav report: {env_id}", "",
             f"[HTML report]({report.path.resolve().as_uri()}) (`{report.path}`), "
             f"map version `{report.map_version or 'none'}`.", ""]
    if report.metrics:
        lines += ["| " + " | ".join(METRIC_HEADERS) + " |",
                  "|" + "---|" * len(METRIC_HEADERS)]
        lines += ["| " + " | ".join(metric_cells(r)) + " |" for r in report.metrics]
    else:
        lines.append("No evaluation runs yet.")
    return "\n".join(lines) + "\n"


@task(name="report", cache_policy=NO_CACHE)
def report_task(warehouse: Path, env_id: str, run_ids: list[str] | None = None,
                out: Path | None = None, ground_truth: Path | None = None) -> dict[str, Any]:
    report = build_report(warehouse, env_id, run_ids, out, ground_truth)
    create_markdown_artifact(markdown=report_markdown(env_id, report),
                             key=artifact_key("report", env_id),
                             description=f"bridgenav report of {env_id}")
    create_table_artifact(table=[{**asdict(r), "label": r.label} for r in report.metrics],
                          key=artifact_key("metrics", env_id),
                          description=f"retrieval metrics of {env_id}")
    return {"path": str(report.path), "map_version": report.map_version,
            "runs": [r.run_id for r in report.metrics], "seconds": round(report.seconds, 2)}
