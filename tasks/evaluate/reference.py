"""The same ranks and metrics in plain numpy: the independent check of the SQL."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tasks.evaluate.ranking import Metrics


class NumpyRanks(NamedTuple):
    best_instance: np.ndarray
    score_true: np.ndarray
    rank: np.ndarray
    n_ties: np.ndarray


def numpy_ranks(
    sim: np.ndarray, crop_instance: np.ndarray, query_true_instance: np.ndarray
) -> NumpyRanks:
    order = np.argsort(crop_instance, kind="stable")
    instances, starts = np.unique(crop_instance[order], return_index=True)
    scores = np.maximum.reduceat(sim[:, order], starts, axis=1)
    true_col = np.searchsorted(instances, query_true_instance)
    if np.any(instances[np.minimum(true_col, len(instances) - 1)] != query_true_instance):
        raise ValueError("a true instance has no crop")
    score_true = scores[np.arange(len(scores)), true_col]
    at_least = (scores >= score_true[:, None]).sum(axis=1) - 1
    ties = (scores == score_true[:, None]).sum(axis=1) - 1
    return NumpyRanks(
        best_instance=instances[np.argmax(scores, axis=1)].astype(np.int32),
        score_true=score_true.astype(np.float64),
        rank=(1 + at_least).astype(np.int32),
        n_ties=ties.astype(np.int32),
    )


def metrics_of(rank: np.ndarray, n_ties: np.ndarray) -> Metrics:
    n = len(rank)
    inverse_sum = math.fsum((1.0 / rank.astype(np.float64)).tolist())
    return Metrics(
        sr=int(np.count_nonzero(rank == 1)) / n,
        mrr=inverse_sum / n,
        mr=n / inverse_sum,
        mean_rank=int(rank.astype(np.int64).sum()) / n,
        n_queries=n,
        n_tied_queries=int(np.count_nonzero(n_ties > 0)),
    )


def numpy_reference(
    sim: np.ndarray, crop_instance: np.ndarray, query_true_instance: np.ndarray
) -> Metrics:
    r = numpy_ranks(sim, crop_instance, query_true_instance)
    return metrics_of(r.rank, r.n_ties)
