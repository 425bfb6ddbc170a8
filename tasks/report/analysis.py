"""Numbers behind the figures: a 2-D PCA of embeddings and top-k retrieval of sample queries."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from tasks.report.data import F32, F64, I32, Photo

T = TypeVar("T")


def spread(items: Sequence[T], k: int) -> list[T]:
    """``k`` items evenly spaced over ``items`` (all of them when there are fewer)."""
    if len(items) <= k:
        return list(items)
    idx = np.unique(np.linspace(0, len(items) - 1, k).round().astype(int))
    return [items[int(i)] for i in idx]


def subsample(n: int, k: int, seed: int = 0) -> NDArray[np.int64]:
    """Sorted indices of a fixed random ``k`` of ``n`` rows (all when n <= k)."""
    if n <= k:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, k, replace=False))


def principal_axes(x: F64, k: int = 2, iters: int = 8, seed: int = 0) -> F64:
    """The first ``k`` principal axes (d x k) of centred rows ``x``, by subspace iteration:
    a few products with ``x`` and one small SVD, instead of a full SVD of ``x``."""
    n, d = x.shape
    width = min(d, n, k + 8)
    basis = np.random.default_rng(seed).standard_normal((d, width))
    for _ in range(iters):
        basis, _ = np.linalg.qr(x.T @ (x @ basis))
    _, _, vt = np.linalg.svd(x @ basis, full_matrices=False)
    axes = basis @ vt[:k].T
    signs = np.sign(axes[np.abs(axes).argmax(axis=0), np.arange(axes.shape[1])])
    axes = axes * np.where(signs == 0, 1.0, signs)
    return np.pad(axes, ((0, 0), (0, k - axes.shape[1])))


def pca_2d(*blocks: F32) -> list[F64]:
    """Project the rows of all blocks on the first two principal axes of their union."""
    x = np.concatenate([b.astype(np.float64) for b in blocks])
    centred = x - x.mean(axis=0)
    xy = centred @ principal_axes(centred)
    bounds = np.cumsum([0, *(len(b) for b in blocks)])
    return [xy[a:b] for a, b in itertools.pairwise(bounds)]


def choose_queries(photos: Sequence[Photo], targets: Sequence[str], run_ranks: dict[str, int],
                   n: int) -> list[Photo]:
    """One query photo per object for ``n`` objects spread over the targets, half of them
    retrieved at rank 1 in the evaluation run and half missed when the run says which."""
    first: dict[str, Photo] = {}
    for p in photos:
        if p.object_name in targets:
            first.setdefault(p.object_name, p)
    ordered = [first[name] for name in sorted(first)]
    if not run_ranks:
        return spread(ordered, n)
    hits = [p for p in ordered if run_ranks.get(p.photo_id) == 1]
    misses = [p for p in ordered if run_ranks.get(p.photo_id, 1) != 1]
    take_missed = min(len(misses), max(n // 2, n - len(hits)))
    chosen = spread(misses, take_missed) + spread(hits, n - take_missed)
    return sorted(chosen, key=lambda p: (p.object_name, p.source_path))


@dataclass(frozen=True)
class Hit:
    instance_id: int
    crop_id: str
    score: float


@dataclass(frozen=True)
class Retrieval:
    photo: Photo
    true_instance: int
    true_rank: int  # instances scoring at least the true one's score (ties count against it)
    run_rank: int | None
    hits: list[Hit]


def retrieve(photo: Photo, query: F32, crops: F32, crop_ids: Sequence[str], crop_instance: I32,
             true_instance: int, run_rank: int | None, k: int) -> Retrieval:
    """The ``k`` best instances for one query; an instance scores its best crop's cosine."""
    scores = crops @ query
    order = np.argsort(-scores, kind="stable")
    instances, first = np.unique(crop_instance[order], return_index=True)
    best_crop = order[first]
    inst_scores = scores[best_crop]
    ranked = np.lexsort((instances, -inst_scores))
    hits = [Hit(int(instances[i]), crop_ids[int(best_crop[i])], float(inst_scores[i]))
            for i in ranked[:k]]
    is_true = instances == true_instance
    true_rank = int((inst_scores >= inst_scores[is_true][0]).sum()) if is_true.any() else 0
    return Retrieval(photo, true_instance, true_rank, run_rank, hits)
