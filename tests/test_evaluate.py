"""SQL ranks and metrics follow the tie rule and agree with the numpy computation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from schemas import validate
from tasks.evaluate import (
    EvalRunInfo,
    build_eval_tables,
    metrics_from_ranks,
    numpy_ranks,
    numpy_reference,
    rank_queries,
)
from tasks.evaluate.bench import bench_eval
from tasks.evaluate.sql_files import load_sql
from tasks.warehouse.catalog import connect, refresh_catalog
from tasks.warehouse.store import write_partition

# Three instances; instance 0 has two crops.
CROP_INSTANCE = np.array([0, 0, 1, 2], dtype=np.int32)
HAND_SIM = np.array(
    [
        [0.875, 0.25, 0.5, 0.125],  # true 0: scores 0.875 / 0.5 / 0.125 -> rank 1
        [0.25, 0.75, 0.75, 0.125],  # true 1: instance 0 ties at 0.75 -> rank 2, one tie
        [0.75, 0.125, 0.5, 0.375],  # true 2: both others above -> rank 3
        [0.5, 0.5, 0.5, 0.5],  # true 0: everyone ties -> rank 3, two ties
    ],
    dtype=np.float32,
)
HAND_TRUE = np.array([0, 1, 2, 0], dtype=np.int32)
HAND_IDS = ["a", "b", "c", "d"]


def _random_case(seed: int, integer_scores: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n_queries, n_crops, n_instances = 50, 120, 17
    crop_instance = np.concatenate(
        [np.arange(n_instances), rng.integers(0, n_instances, n_crops - n_instances)]
    )
    rng.shuffle(crop_instance)
    crop_instance = (crop_instance * 3 + 5).astype(np.int32)  # sparse, non-zero-based ids
    if integer_scores:  # match counts, as from SIFT: many ties
        sim = rng.integers(0, 6, (n_queries, n_crops)).astype(np.float32)
    else:
        sim = rng.standard_normal((n_queries, n_crops)).astype(np.float32)
    true = rng.choice(np.unique(crop_instance), n_queries).astype(np.int32)
    return sim, crop_instance, true


def test_hand_made_ties() -> None:
    ranks = rank_queries(HAND_SIM, CROP_INSTANCE, HAND_TRUE, HAND_IDS)
    assert ranks.column("query_id").to_pylist() == HAND_IDS
    assert ranks.column("rank").to_pylist() == [1, 2, 3, 3]
    assert ranks.column("n_ties").to_pylist() == [0, 1, 0, 2]
    assert ranks.column("best_instance").to_pylist() == [0, 0, 0, 0]
    assert ranks.column("score_true").to_pylist() == [0.875, 0.75, 0.375, 0.5]
    m = metrics_from_ranks(ranks)
    assert m["sr"] == 0.25  # the tied query is not a success
    assert m["mrr"] == pytest.approx((1 + 1 / 2 + 1 / 3 + 1 / 3) / 4)
    assert m["mr"] == pytest.approx(24 / 13)
    assert m["mean_rank"] == 2.25
    assert m["n_queries"] == 4
    assert m["n_tied_queries"] == 2
    assert numpy_reference(HAND_SIM, CROP_INSTANCE, HAND_TRUE) == m


@pytest.mark.parametrize("integer_scores", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_sql_matches_numpy(seed: int, integer_scores: bool) -> None:
    sim, crop_instance, true = _random_case(seed, integer_scores)
    ranks = rank_queries(sim, crop_instance, true, [f"q{i}" for i in range(len(sim))])
    ref = numpy_ranks(sim, crop_instance, true)
    np.testing.assert_array_equal(ranks.column("rank").to_numpy(), ref.rank)
    np.testing.assert_array_equal(ranks.column("n_ties").to_numpy(), ref.n_ties)
    np.testing.assert_array_equal(ranks.column("best_instance").to_numpy(), ref.best_instance)
    np.testing.assert_array_equal(ranks.column("score_true").to_numpy(), ref.score_true)
    assert metrics_from_ranks(ranks) == numpy_reference(sim, crop_instance, true)


def test_true_instance_without_crops_is_refused() -> None:
    with pytest.raises(ValueError, match="without any crop"):
        rank_queries(HAND_SIM, CROP_INSTANCE, np.array([0, 1, 2, 9], np.int32), HAND_IDS)


def _run_info(run_id: str = "run-1") -> EvalRunInfo:
    return EvalRunInfo(
        env_id="home", run_id=run_id, method="sift", deblur="none", link_source="ground_truth",
        map_version="import-abc", code_version="test", seed=0, created_ns=1, fingerprint="f" * 64,
        input_fingerprints={"photos": "p"},
    )


def test_eval_tables_are_valid_and_metrics_sql_runs_on_the_catalog(tmp_path: Path) -> None:
    ranks = rank_queries(HAND_SIM, CROP_INSTANCE, HAND_TRUE, HAND_IDS)
    metrics = metrics_from_ranks(ranks)
    names = {0: "mug", 1: "cup", 2: "bowl"}
    tables = build_eval_tables(_run_info(), ranks, metrics, object_names=names)
    for name, table in tables.items():
        validate(name, table)
    assert tables["eval_ranks"].column("object_name").to_pylist() == ["mug", "cup", "bowl", "mug"]
    result = tables["eval_results"].to_pylist()[0]
    assert (result["method"], result["sr"], result["n_tied_queries"]) == ("sift", 0.25, 2)

    for name, table in tables.items():
        write_partition(tmp_path, name, table, "f" * 64)
    refresh_catalog(tmp_path)
    con = connect(tmp_path)
    try:
        rows = con.execute(load_sql("metrics")).fetchall()
    finally:
        con.close()
    assert rows == [("run-1", 4, 0.25, metrics["mrr"], metrics["mr"], 2.25, 2)]


def test_unknown_method_is_refused() -> None:
    with pytest.raises(ValueError, match="method"):
        EvalRunInfo(
            env_id="home", run_id="r", method="superglue", deblur="none",
            link_source="ground_truth", map_version="m", code_version="c", seed=0,
            created_ns=0, fingerprint="f",
        )


def test_bench_paths_agree() -> None:
    result = bench_eval(n_queries=64, n_crops=300, n_instances=30, dim=64, repeats=1)
    assert result["identical"]
    assert (result["queries"], result["crops"], result["instances"]) == (64, 300, 30)
    assert result["product_s"] > 0 and result["numpy_s"] > 0
