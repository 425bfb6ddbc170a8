"""eval_runs / eval_ranks / eval_results rows for one evaluation run."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field

import pyarrow as pa

from schemas import validate
from tasks.evaluate.ranking import Metrics

METHODS = ("pretrained", "sift", "simview", "crossia", "crossia_dann")
REPORT_NAMES = {
    "pretrained": "Pretrained encoder (ImageNet)",
    "sift": "SIFT matching",
    "simview": "SimView",
    "crossia": "CrossIA",
    "crossia_dann": "CrossIA + DANN",
}
LINK_SOURCES = ("ground_truth", "retrieval", "manual")


@dataclass(frozen=True)
class EvalRunInfo:
    env_id: str
    run_id: str
    method: str
    deblur: str
    link_source: str
    map_version: str
    code_version: str
    seed: int
    created_ns: int
    fingerprint: str
    model_version: str | None = None
    shots: int | None = None
    input_fingerprints: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r} is not one of {METHODS}")
        if self.link_source not in LINK_SOURCES:
            raise ValueError(f"link_source {self.link_source!r} is not one of {LINK_SOURCES}")


def build_eval_tables(
    run: EvalRunInfo,
    ranks: pa.Table,
    metrics: Metrics,
    *,
    object_names: Mapping[int, str],
) -> dict[str, pa.Table]:
    """The three evaluation tables; ``object_names`` names each true instance's object."""
    n = ranks.num_rows
    true_instances = ranks.column("true_instance").to_pylist()
    unnamed = sorted({i for i in true_instances if i not in object_names})
    if unnamed:
        raise ValueError(f"no object name for true instances {unnamed[:10]}")
    if metrics["n_queries"] != n:
        raise ValueError(f"metrics cover {metrics['n_queries']} queries, ranks has {n}")
    keys = {"robot_id": None, "env_id": run.env_id, "run_id": run.run_id}
    fp = run.fingerprint

    def const(value: object, count: int = 1) -> list[object]:
        return [value] * count

    eval_runs = pa.table(
        {
            **{k: const(v) for k, v in keys.items()},
            "method": [run.method],
            "model_version": [run.model_version],
            "shots": pa.array([run.shots], pa.int32()),
            "deblur": [run.deblur],
            "link_source": [run.link_source],
            "map_version": [run.map_version],
            "input_fingerprints_json": [json.dumps(dict(run.input_fingerprints), sort_keys=True)],
            "code_version": [run.code_version],
            "seed": [run.seed],
            "created_ns": [run.created_ns],
            "fingerprint": [fp],
        }
    )
    eval_ranks = pa.table(
        {
            **{k: pa.array(const(v, n), pa.string()) for k, v in keys.items()},
            "query_id": ranks.column("query_id"),
            "object_name": [object_names[i] for i in true_instances],
            "true_instance": ranks.column("true_instance"),
            "best_instance": ranks.column("best_instance"),
            "score_true": ranks.column("score_true"),
            "rank": ranks.column("rank"),
            "n_ties": ranks.column("n_ties"),
            "fingerprint": const(fp, n),
        }
    )
    eval_results = pa.table(
        {
            **{k: const(v) for k, v in keys.items()},
            "method": [run.method],
            "shots": pa.array([run.shots], pa.int32()),
            "deblur": [run.deblur],
            "n_queries": [metrics["n_queries"]],
            "sr": [metrics["sr"]],
            "mrr": [metrics["mrr"]],
            "mr": [metrics["mr"]],
            "mean_rank": [metrics["mean_rank"]],
            "n_tied_queries": [metrics["n_tied_queries"]],
            "fingerprint": [fp],
        }
    )
    return {
        "eval_runs": validate("eval_runs", eval_runs),
        "eval_ranks": validate("eval_ranks", eval_ranks),
        "eval_results": validate("eval_results", eval_results),
    }
