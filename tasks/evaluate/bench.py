"""Time the product's evaluation path (matmul + SQL) against plain numpy, in one process."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypedDict

import duckdb
import numpy as np

from tasks.evaluate.ranking import metrics_from_ranks, rank_queries
from tasks.evaluate.reference import metrics_of, numpy_ranks


class BenchResult(TypedDict):
    queries: int
    crops: int
    instances: int
    product_s: float
    numpy_s: float
    ratio: float
    identical: bool


def _unit_rows(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    x = rng.standard_normal((n, dim), dtype=np.float32)
    unit: np.ndarray = x / np.linalg.norm(x, axis=1, keepdims=True)
    return unit


def _seconds(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def bench_eval(
    n_queries: int = 640,
    n_crops: int = 2000,
    n_instances: int = 145,
    dim: int = 1280,
    seed: int = 0,
    repeats: int = 5,
) -> BenchResult:
    rng = np.random.default_rng(seed)
    queries = _unit_rows(rng, n_queries, dim)
    crops = _unit_rows(rng, n_crops, dim)
    crop_instance = np.concatenate(
        [np.arange(n_instances), rng.integers(0, n_instances, n_crops - n_instances)]
    ).astype(np.int32)
    true_instance = rng.integers(0, n_instances, n_queries).astype(np.int32)
    query_ids = [f"q{i:05d}" for i in range(n_queries)]
    con = duckdb.connect()

    def product() -> tuple[object, ...]:
        ranks = rank_queries(queries @ crops.T, crop_instance, true_instance, query_ids, con)
        m = metrics_from_ranks(ranks, con)
        return (ranks.column("rank").to_pylist(), ranks.column("n_ties").to_pylist(),
                ranks.column("best_instance").to_pylist(), m)

    def plain_numpy() -> tuple[object, ...]:
        r = numpy_ranks(queries @ crops.T, crop_instance, true_instance)
        m = metrics_of(r.rank, r.n_ties)
        return r.rank.tolist(), r.n_ties.tolist(), r.best_instance.tolist(), m

    identical = product() == plain_numpy()
    # Interleaved so that load from other processes hits both paths alike.
    timings = [(_seconds(product), _seconds(plain_numpy)) for _ in range(repeats)]
    product_s = float(np.median([p for p, _ in timings]))
    numpy_s = float(np.median([n for _, n in timings]))
    con.close()
    return BenchResult(
        queries=n_queries,
        crops=n_crops,
        instances=n_instances,
        product_s=product_s, numpy_s=numpy_s, ratio=product_s / numpy_s, identical=identical
    )


if __name__ == "__main__":
    print(bench_eval())
