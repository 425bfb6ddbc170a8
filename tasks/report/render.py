"""Write an environment's report: one self-contained static HTML file (an object of the store
for a remote warehouse)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from tasks.report import sections
from tasks.report.data import MetricRow, Warehouse
from tasks.report.page import document
from tasks.warehouse.location import (
    WarehouseFile,
    WarehouseRoot,
    warehouse_file,
    write_bytes_atomic,
)
from tasks.warehouse.store import safe_key

LATEST = "report-latest.html"


@dataclass(frozen=True)
class Report:
    path: WarehouseFile
    metrics: list[MetricRow]
    map_version: str | None
    seconds: float


def report_file(warehouse: WarehouseRoot, env_id: str, name: str) -> WarehouseFile:
    """A file of the environment's report folder, ``<warehouse>/reports/<env_id>/``."""
    return warehouse_file(warehouse, f"reports/{safe_key(env_id)}/{name}")


def build_report(warehouse: WarehouseRoot, env_id: str, run_ids: list[str] | None = None,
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
            sections.locate_section(ctx),
            sections.map_section(ctx, ground_truth),
            sections.quality_section(ctx),
        ]
    runs = ", ".join(r.run_id for r in ctx.metrics) or "none"
    meta = [f"map version: {ctx.map_version or 'none'}",
            f"evaluation runs: {runs}" + (" (newest per method, shots, deblur)"
                                          if run_ids is None else ""),
            f"warehouse: {warehouse}",
            f"generated {now.isoformat(timespec='seconds')}"]
    html = document(f"bridgenav report: {env_id}", meta, parts).encode("utf-8")
    path: WarehouseFile
    if out is None:
        path = report_file(warehouse, env_id, f"report-{now.strftime('%Y%m%dT%H%M%SZ')}.html")
        write_bytes_atomic(path, html)
        write_bytes_atomic(report_file(warehouse, env_id, LATEST), html)
    else:
        path = out
        write_bytes_atomic(path, html)
    return Report(path, ctx.metrics, ctx.map_version, time.perf_counter() - started)


def write_report(warehouse: WarehouseRoot, env_id: str, run_ids: list[str] | None = None,
                 out: Path | None = None, ground_truth: Path | None = None) -> WarehouseFile:
    """Write the report (to ``out``, else to ``<warehouse>/reports/<env_id>/report-<UTC
    timestamp>.html`` and ``report-latest.html``) and return its path (a URL for a remote
    warehouse).

    ``run_ids`` picks the evaluation runs of the metrics table (default: the newest run of each
    method, shots and deblur option); ``ground_truth`` is a generated world's gt/objects.json
    (or its gt/ or world folder), whose target centres are drawn on the map."""
    return build_report(warehouse, env_id, run_ids, out, ground_truth).path
