"""Ranks and metrics through the SQL in schemas/sql/, fed by a similarity matrix from numpy."""

from __future__ import annotations

from typing import TypedDict

import duckdb
import numpy as np
import pyarrow as pa

from tasks.evaluate.sql_files import load_sql


class Metrics(TypedDict):
    sr: float
    mrr: float
    mr: float
    mean_rank: float
    n_queries: int
    n_tied_queries: int


def _check_inputs(
    sim: np.ndarray, crop_instance: np.ndarray, query_true_instance: np.ndarray, n_ids: int
) -> None:
    if sim.ndim != 2:
        raise ValueError(f"sim must be n_queries x n_crops, got shape {sim.shape}")
    n_queries, n_crops = sim.shape
    if crop_instance.shape != (n_crops,):
        raise ValueError(f"crop_instance has shape {crop_instance.shape}, sim has {n_crops} crops")
    if query_true_instance.shape != (n_queries,) or n_ids != n_queries:
        raise ValueError(
            f"{n_queries} queries in sim, {query_true_instance.shape[0]} true instances, "
            f"{n_ids} query ids"
        )
    missing = np.setdiff1d(query_true_instance, crop_instance)
    if missing.size:
        raise ValueError(f"true instances without any crop: {missing[:10].tolist()}")


def _similarity_table(sim: np.ndarray, crop_instance: np.ndarray) -> pa.Table:
    """One row per (query, crop); the crop's instance is carried along so SQL needs no join."""
    n_queries, n_crops = sim.shape
    flat = np.ascontiguousarray(sim, dtype=np.float32).reshape(-1)
    return pa.table(
        {
            "query_idx": np.repeat(np.arange(n_queries, dtype=np.int32), n_crops),
            "instance_id": np.tile(crop_instance.astype(np.int32, copy=False), n_queries),
            "sim": flat,
        }
    )


def rank_queries(
    sim: np.ndarray,
    crop_instance: np.ndarray,
    query_true_instance: np.ndarray,
    query_ids: list[str],
    con: duckdb.DuckDBPyConnection | None = None,
) -> pa.Table:
    """Per query: true and best instance, the true score, its tie-aware rank and tie count."""
    _check_inputs(sim, crop_instance, query_true_instance, len(query_ids))
    db = con if con is not None else duckdb.connect()
    queries = pa.table(
        {
            "query_idx": np.arange(len(query_ids), dtype=np.int32),
            "query_id": pa.array(query_ids, pa.string()),
            "true_instance": query_true_instance.astype(np.int32, copy=False),
        }
    )
    db.register("similarities", _similarity_table(sim, crop_instance))
    db.register("queries", queries)
    try:
        db.execute(
            f"CREATE OR REPLACE TEMP TABLE instance_scores AS {load_sql('instance_scores')}"
        )
        ranks = db.sql(load_sql("ranks")).to_arrow_table()
        db.execute("DROP TABLE instance_scores")
    finally:
        db.unregister("similarities")
        db.unregister("queries")
        if con is None:
            db.close()
    return ranks


def metrics_from_ranks(ranks: pa.Table, con: duckdb.DuckDBPyConnection | None = None) -> Metrics:
    """SR, MRR, MR and mean rank of one run's ranks (metrics.sql over an eval_ranks relation)."""
    if ranks.num_rows == 0:
        raise ValueError("no ranks to compute metrics from")
    if "run_id" in ranks.column_names and len(ranks.column("run_id").unique()) != 1:
        raise ValueError("ranks of several runs; metrics_from_ranks takes one run")
    one_run = ranks if "run_id" in ranks.column_names else ranks.append_column(
        "run_id", pa.array([""] * ranks.num_rows, pa.string())
    )
    db = con if con is not None else duckdb.connect()
    db.register("eval_ranks", one_run)
    try:
        rows = db.execute(load_sql("metrics")).fetchall()
    finally:
        db.unregister("eval_ranks")
        if con is None:
            db.close()
    ((_, n_queries, sr, mrr, mr, mean_rank, n_tied),) = rows
    return Metrics(
        sr=float(sr), mrr=float(mrr), mr=float(mr), mean_rank=float(mean_rank),
        n_queries=int(n_queries), n_tied_queries=int(n_tied),
    )
