"""What `bridgenav status` shows: each stage's latest run and whether its outputs still match."""

from __future__ import annotations

import datetime as dt
import json
from typing import Any

from tasks.stage_specs import STAGES
from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.location import WarehouseRoot, exists
from tasks.warehouse.store import partition_fingerprint

_LATEST = """
SELECT env_id, robot_id, log_id, stage, status, fingerprint, finished_ns, wall_s,
       partition_json
FROM (
    SELECT *, row_number() OVER (
        PARTITION BY env_id, coalesce(log_id, ''), stage ORDER BY finished_ns DESC) AS k
    FROM stage_runs
) WHERE k = 1
ORDER BY env_id, log_id NULLS FIRST, finished_ns
"""


def stage_status(root: WarehouseRoot) -> list[dict[str, Any]]:
    if not exists(root):
        return []
    refresh_catalog(root)
    con = connect(root)
    try:
        rows = con.execute(_LATEST).fetchall()
        cols = [d[0] for d in con.description]
    finally:
        con.close()
    out = []
    for values in rows:
        r = dict(zip(cols, values, strict=True))
        r["finished"] = dt.datetime.fromtimestamp(r["finished_ns"] / 1e9, dt.UTC).strftime(
            "%Y-%m-%d %H:%M:%S"
        )
        r["cache"] = _cache_state(root, r)
        out.append(r)
    return out


def _cache_state(root: WarehouseRoot, run: dict[str, Any]) -> str:
    """'current' when the stage's output partitions still hold its latest fingerprint."""
    spec = STAGES.get(run["stage"])
    if run["status"] == "failed":
        return "failed"
    values = json.loads(run["partition_json"] or "{}")
    if spec is None or not values:
        return "unknown"
    held = {partition_fingerprint(root, t, values) for t in spec.outputs}
    return "current" if held == {run["fingerprint"]} else "stale"
