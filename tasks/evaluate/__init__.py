"""Retrieval evaluation: instance scores, tie-aware ranks and SR / MRR / MR in DuckDB SQL."""

from tasks.evaluate.ranking import Metrics, metrics_from_ranks, rank_queries
from tasks.evaluate.reference import numpy_ranks, numpy_reference
from tasks.evaluate.tables import METHODS, REPORT_NAMES, EvalRunInfo, build_eval_tables

__all__ = [
    "METHODS",
    "REPORT_NAMES",
    "EvalRunInfo",
    "Metrics",
    "build_eval_tables",
    "metrics_from_ranks",
    "numpy_ranks",
    "numpy_reference",
    "rank_queries",
]
