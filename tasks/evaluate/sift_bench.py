"""SIFT matching cost: per-pair time, naive vs batched, and the projected full-size time.

Run as ``python -m tasks.evaluate.sift_bench QUERY_DIR CROP_DIR`` with folders of images
(phone-like photos, robot-like crops).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np
from PIL import Image

from tasks.evaluate.sift import (
    PHOTO_LONG_SIDE,
    PHOTO_MAX_KEYPOINTS,
    pair_match_count,
    sift_descriptors,
    sift_scores,
)

FULL_QUERIES = 640
FULL_CROPS = 2000


class SiftBench(TypedDict):
    query_keypoints_mean: float
    crop_keypoints_mean: float
    describe_query_ms: float
    describe_crop_ms: float
    naive_pair_ms: float
    batched_pair_ms: float
    projected_naive_s: float
    projected_batched_s: float
    identical: bool


def bench_sift(
    queries: Sequence[np.ndarray], crops: Sequence[np.ndarray], naive_pairs: int = 400
) -> SiftBench:
    t0 = time.perf_counter()
    query_descs = [sift_descriptors(q, PHOTO_MAX_KEYPOINTS, PHOTO_LONG_SIDE) for q in queries]
    t1 = time.perf_counter()
    crop_descs = [sift_descriptors(c) for c in crops]
    t2 = time.perf_counter()
    describe_q = (t1 - t0) / len(queries)
    describe_c = (t2 - t1) / len(crops)

    start = time.perf_counter()
    scores = sift_scores(queries, crops)
    batched_pair = (time.perf_counter() - start - (t2 - t0)) / scores.size

    n_sample = max(1, naive_pairs // len(queries))
    start = time.perf_counter()
    naive = np.array(
        [[pair_match_count(q, c) for c in crop_descs[:n_sample]] for q in query_descs],
        np.float32,
    )
    naive_pair = (time.perf_counter() - start) / naive.size

    describe_full = FULL_QUERIES * describe_q + FULL_CROPS * describe_c
    pairs_full = FULL_QUERIES * FULL_CROPS
    return SiftBench(
        query_keypoints_mean=float(np.mean([len(d) for d in query_descs])),
        crop_keypoints_mean=float(np.mean([len(d) for d in crop_descs])),
        describe_query_ms=describe_q * 1e3,
        describe_crop_ms=describe_c * 1e3,
        naive_pair_ms=naive_pair * 1e3,
        batched_pair_ms=batched_pair * 1e3,
        projected_naive_s=describe_full + pairs_full * naive_pair,
        projected_batched_s=describe_full + pairs_full * batched_pair,
        identical=bool(np.array_equal(naive, scores[:, :n_sample])),
    )


def _load(folder: Path, limit: int) -> list[np.ndarray]:
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in {".jpg", ".png"})
    return [np.asarray(Image.open(p).convert("RGB")) for p in files[:limit]]


if __name__ == "__main__":
    query_dir, crop_dir = Path(sys.argv[1]), Path(sys.argv[2])
    print(bench_sift(_load(query_dir, 8), _load(crop_dir, FULL_CROPS)))
