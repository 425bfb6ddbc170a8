"""Write an environment's report: one self-contained static HTML file."""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from tasks.report import sections
from tasks.report.data import MetricRow, Warehouse
from tasks.report.page import document
from tasks.warehouse.store import safe_key

LATEST = "report-latest.html"


@dataclass(frozen=True)
class Report:
    path: Path
    metrics: list[MetricRow]
    map_version: str | None
    seconds: float


def report_dir(warehouse: Path, env_id: str) -> Path:
    return warehouse / "reports" / safe_key(env_id)


def atomic_write(path: Path, content: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with tmp.open("w", encoding="utf-8") as fh:
            fh.write(content)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def build_report(warehouse: Path, env_id: str, run_ids: list[str] | None = None,
                 out: Path | None = None, ground_truth: Path | None = None) -> Report:
    """Render the report and write it to ``out``, or to a timestamped file in the
    environment's report folder that ``report-latest.html`` then mirrors."""
    started = time.perf_counter()
    now = datetime.now(UTC)
    with Warehouse(warehouse) as wh:
        ctx = sections.load_context(wh, env_id, run_ids)
        parts = [
            sections.metrics_section(ctx),
            sections.curves_section(ctx),
            sections.latent_section(ctx),
            sections.retrieval_section(ctx),
            sections.map_section(ctx, ground_truth),
            sections.quality_section(ctx),
        ]
    runs = ", ".join(r.run_id for r in ctx.metrics) or "none"
    meta = [f"map version: {ctx.map_version or 'none'}",
            f"evaluation runs: {runs}" + (" (newest per method, shots, deblur)"
                                          if run_ids is None else ""),
            f"warehouse: {warehouse}",
            f"generated {now.isoformat(timespec='seconds')}"]
    html = document(f"bridgenav report: {env_id}", meta, parts)
    if out is None:
        folder = report_dir(warehouse, env_id)
        path = folder / f"report-{now.strftime('%Y%m%dT%H%M%SZ')}.html"
        atomic_write(path, html)
        atomic_write(folder / LATEST, html)
    else:
        path = out
        atomic_write(path, html)
    return Report(path, ctx.metrics, ctx.map_version, time.perf_counter() - started)


def write_report(warehouse: Path, env_id: str, run_ids: list[str] | None = None,
                 out: Path | None = None, ground_truth: Path | None = None) -> Path:
    """Write the report (to ``out``, else to ``<warehouse>/reports/<env_id>/report-<UTC
    timestamp>.html`` and ``report-latest.html``) and return its path.

    ``run_ids`` picks the evaluation runs of the metrics table (default: the newest run of each
    method, shots and deblur option); ``ground_truth`` is a generated world's gt/objects.json
    (or its gt/ or world folder), whose target centres are drawn on the map."""
    return build_report(warehouse, env_id, run_ids, out, ground_truth).path
