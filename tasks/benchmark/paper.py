"""The paper's Tables I and II (method.md section 5) and our table beside them."""

from __future__ import annotations

from typing import Any

from tasks.evaluate.tables import REPORT_NAMES

#: (method, shots, deblurred) -> (SR, MRR, MR) as published; SuperGlue's row is our SIFT row.
PAPER: dict[tuple[str, int | None, bool], tuple[float, float, float]] = {
    ("sift", None, False): (0.275, 0.365, 2.73),
    ("sift", None, True): (0.281, 0.370, 2.70),
    ("pretrained", None, False): (0.293, 0.413, 2.41),
    ("pretrained", None, True): (0.290, 0.416, 2.40),
    ("simview", None, False): (0.066, 0.115, 8.64),
    ("simview", None, True): (0.034, 0.097, 10.3),
    ("crossia", 5, True): (0.751, 0.812, 1.24),
    ("crossia_dann", 5, True): (0.753, 0.820, 1.21),
    ("crossia", 1, True): (0.421, float("nan"), float("nan")),
    ("crossia", 3, True): (0.646, float("nan"), float("nan")),
    ("crossia_dann", 1, True): (0.587, float("nan"), float("nan")),
    ("crossia_dann", 3, True): (0.690, float("nan"), float("nan")),
}

#: What `bridgenav benchmark` evaluates: (method, shots, deblurred).
PROTOCOL: tuple[tuple[str, int | None, bool], ...] = (
    ("sift", None, False),
    ("sift", None, True),
    ("pretrained", None, False),
    ("pretrained", None, True),
    ("simview", None, False),
    ("simview", None, True),
    ("crossia", 5, False),
    ("crossia", 5, True),
    ("crossia_dann", 5, True),
    ("crossia", 1, True),
    ("crossia", 3, True),
    ("crossia_dann", 1, True),
    ("crossia_dann", 3, True),
)


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None or x != x else f"{x:.{digits}f}"


def benchmark_markdown(rows: list[dict[str, Any]], deblur_method: str) -> str:
    """Rows: method, shots, deblurred, sr, mrr, mr, mean_rank, n_queries, train_s, eval_s."""
    lines = [
        "| method | shots | deblur | SR | MRR | MR | mean rank | queries | paper SR | paper MRR "
        "| paper MR | train s | eval s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = PAPER.get(
            (
                r["method"],
                r["shots"] if r["method"] in ("crossia", "crossia_dann") else None,
                r["deblurred"],
            )
        )
        p_sr, p_mrr, p_mr = paper if paper else (None, None, None)
        lines.append(
            f"| {REPORT_NAMES.get(r['method'], r['method'])} | {r['shots'] or '-'} | "
            f"{deblur_method if r['deblurred'] else 'no'} | {_fmt(r['sr'])} | {_fmt(r['mrr'])} | "
            f"{_fmt(r['mr'], 2)} | {_fmt(r['mean_rank'], 2)} | {r['n_queries']} | {_fmt(p_sr)} | "
            f"{_fmt(p_mrr)} | {_fmt(p_mr, 2)} | {_fmt(r.get('train_s'), 0)} | "
            f"{_fmt(r.get('eval_s'), 1)} |"
        )
    return "\n".join(lines)
