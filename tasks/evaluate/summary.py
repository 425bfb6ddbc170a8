"""The results table people read: one row per evaluation run, from the warehouse's SQL views."""

from __future__ import annotations

from typing import Any

from tasks.evaluate.tables import REPORT_NAMES
from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.location import WarehouseRoot

_SQL = """
SELECT r.run_id, r.method, r.shots, r.deblur, r.n_queries, r.sr, r.mrr, r.mr, r.mean_rank,
       r.n_tied_queries, u.link_source, u.model_version, u.created_ns
FROM eval_results r JOIN eval_runs u USING (env_id, run_id)
WHERE r.env_id = ? {runs}
ORDER BY u.created_ns
"""


def results_rows(
    root: WarehouseRoot, env_id: str, run_ids: list[str] | None = None
) -> list[dict[str, Any]]:
    refresh_catalog(root)
    con = connect(root)
    try:
        runs = f"AND r.run_id IN ({', '.join('?' for _ in run_ids)})" if run_ids else ""
        cur = con.execute(_SQL.format(runs=runs), [env_id, *(run_ids or [])])
        cols = [d[0] for d in cur.description]
        return [dict(zip(cols, row, strict=True)) for row in cur.fetchall()]
    finally:
        con.close()


def results_markdown(rows: list[dict[str, Any]]) -> str:
    head = (
        "| method | shots | deblur | queries | SR | MRR | MR | mean rank | tied | links |\n"
        "|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"| {REPORT_NAMES.get(r['method'], r['method'])} | {r['shots'] or '-'} | "
            f"{r['deblur']} | {r['n_queries']} | {r['sr']:.3f} | {r['mrr']:.3f} | {r['mr']:.2f} | "
            f"{r['mean_rank']:.2f} | {r['n_tied_queries']} | {r['link_source']} |"
        )
    return "\n".join(lines)
