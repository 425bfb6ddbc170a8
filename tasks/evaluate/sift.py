"""The "SIFT matching" baseline: a crop scores the number of mutual, ratio-tested SIFT matches.

``pair_match_count`` is the textbook version (cv2.BFMatcher.knnMatch, k=2, both ways) for one
pair of images.  ``sift_scores`` computes exactly the same counts for all pairs at once: each
query's descriptors meet every crop descriptor in one matrix product per chunk of crops, and the
per-crop nearest / second-nearest neighbours are read off a padded (query kp, crop kp, crop)
array.  SIFT descriptors hold small integers, so the float32 squared distances are exact and
the counts equal the BFMatcher ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

RATIO = 0.8
PHOTO_LONG_SIDE = 480
PHOTO_MAX_KEYPOINTS = 300
_DIM = 128


def sift_descriptors(
    rgb: np.ndarray, max_keypoints: int | None = None, long_side: int | None = None
) -> np.ndarray:
    """float32 (n, 128) descriptors of the grayscale image, after an optional downscale."""
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    h, w = gray.shape
    if long_side is not None and max(h, w) > long_side:
        scale = long_side / max(h, w)
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
    sift = cv2.SIFT_create(nfeatures=max_keypoints or 0)  # type: ignore[attr-defined]
    _, desc = sift.detectAndCompute(gray, None)
    if desc is None:
        return np.zeros((0, _DIM), np.float32)
    return np.asarray(desc, np.float32)


def _ratio_matches(a: np.ndarray, b: np.ndarray, ratio: float) -> dict[int, int]:
    if len(a) < 1 or len(b) < 2:
        return {}
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    out: dict[int, int] = {}
    for pair in matcher.knnMatch(a, b, k=2):
        if len(pair) == 2 and pair[0].distance < ratio * pair[1].distance:
            out[pair[0].queryIdx] = pair[0].trainIdx
    return out


def pair_match_count(query_desc: np.ndarray, crop_desc: np.ndarray, ratio: float = RATIO) -> int:
    """Mutual ratio-test matches between two descriptor sets, one BFMatcher call each way."""
    forward = _ratio_matches(query_desc, crop_desc, ratio)
    backward = _ratio_matches(crop_desc, query_desc, ratio)
    return sum(1 for i, j in forward.items() if backward.get(j) == i)


_PAD = np.float32(1e30)  # squared distance of a padding slot: never a nearest neighbour


@dataclass(frozen=True)
class _CropChunk:
    """Crops of similar keypoint count, descriptors padded to the chunk's largest count.

    Rows of ``augmented`` are slot-major (slot j of every crop, then slot j + 1) and hold
    (-2 d, 1, |d|^2), so one product with (q, |q|^2, 1) gives squared distances directly.
    """

    crop_idx: np.ndarray  # (m,) positions in the caller's crop list
    augmented: np.ndarray  # (k * m, 130)
    counts: np.ndarray  # (m,)

    @property
    def shape(self) -> tuple[int, int]:
        m = len(self.crop_idx)
        return len(self.augmented) // m, m


def _chunks(descs: Sequence[np.ndarray], chunk_size: int) -> list[_CropChunk]:
    counts = np.array([len(d) for d in descs], np.int64)
    order = np.argsort(counts, kind="stable")
    chunks = []
    for start in range(0, len(order), chunk_size):
        idx = order[start : start + chunk_size]
        k = max(2, int(counts[idx].max()))
        slots = np.zeros((k, len(idx), _DIM + 2), np.float32)
        slots[:, :, _DIM] = 1.0
        slots[:, :, _DIM + 1] = _PAD
        for col, c in enumerate(idx):
            d = descs[c]
            slots[: len(d), col, :_DIM] = -2.0 * d
            slots[: len(d), col, _DIM + 1] = np.einsum("ij,ij->i", d, d)
        chunks.append(_CropChunk(idx, slots.reshape(-1, _DIM + 2), counts[idx]))
    return chunks


def _passes(first_sq: np.ndarray, second_sq: np.ndarray, ratio: float) -> np.ndarray:
    # The comparison made on cv2.DMatch distances: float32 square roots, compared in double.
    first = np.sqrt(first_sq).astype(np.float64)
    second = np.sqrt(second_sq).astype(np.float64)
    result: np.ndarray = first < ratio * second
    return result


def _two_smallest(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Over the first axis: index of the smallest, the smallest, and the second smallest.

    A running update, one row at a time, so every step is a contiguous elementwise op.  An
    equal second value makes ``second == first``, which fails the ratio test as it should.
    """
    first = rows[0].copy()
    second = np.full_like(first, _PAD)
    first_idx = np.zeros(first.shape, np.int64)
    for i in range(1, len(rows)):
        row = rows[i]
        np.minimum(second, np.maximum(first, row), out=second)
        np.putmask(first_idx, row < first, i)
        np.minimum(first, row, out=first)
    return first_idx, first, second


def _chunk_counts(
    sq: np.ndarray, backward_ok: np.ndarray, backward_best: np.ndarray, chunk: _CropChunk,
    ratio: float,
) -> np.ndarray:
    """Mutual matches per crop of one chunk.

    ``sq`` is (query kp, slot, crop) squared distances; ``backward_ok`` and ``backward_best``
    are (slot, crop): whether the crop keypoint's nearest query keypoint passes the ratio
    test, and that nearest squared distance.
    """
    m = sq.shape[2]
    j1, d1, d2 = _two_smallest(sq.transpose(1, 0, 2))  # query kp -> keypoints of each crop
    forward_ok = _passes(d1, d2, ratio) & (chunk.counts >= 2)[None, :]
    crops = np.arange(m)[None, :]
    # Mutual: the crop keypoint's unique nearest query keypoint is the one that chose it.
    mutual = forward_ok & backward_ok[j1, crops] & (d1 == backward_best[j1, crops])
    counts: np.ndarray = mutual.sum(axis=0)
    return counts


def sift_scores(
    queries: Sequence[np.ndarray],
    crops: Sequence[np.ndarray],
    max_keypoints: int | None = PHOTO_MAX_KEYPOINTS,
    crop_max_keypoints: int | None = None,
    photo_long_side: int | None = PHOTO_LONG_SIDE,
    ratio: float = RATIO,
    chunk_size: int = 256,
) -> np.ndarray:
    """(n_queries, n_crops) float32 counts of mutual ratio-test SIFT matches.

    Query photos are downscaled to ``photo_long_side`` and keep their ``max_keypoints``
    strongest keypoints; crops (small already) keep all unless ``crop_max_keypoints`` is set.
    """
    query_descs = [sift_descriptors(q, max_keypoints, photo_long_side) for q in queries]
    crop_descs = [sift_descriptors(c, crop_max_keypoints) for c in crops]
    chunks = _chunks(crop_descs, chunk_size)
    all_slots = np.concatenate([c.augmented for c in chunks]) if chunks else None
    scores = np.zeros((len(queries), len(crops)), np.float32)
    for qi, q in enumerate(query_descs):
        if len(q) == 0 or all_slots is None:
            continue
        augmented = np.concatenate(
            [q, np.einsum("ij,ij->i", q, q)[:, None], np.ones((len(q), 1), np.float32)], axis=1
        )
        sq_all = augmented @ all_slots.T  # one product per query over every crop keypoint
        _, e1, e2 = _two_smallest(sq_all)  # crop kp -> nearest query keypoints
        backward_ok = _passes(e1, e2, ratio) & (len(q) >= 2)
        offset = 0
        for chunk in chunks:
            k, m = chunk.shape
            part = slice(offset, offset + k * m)
            scores[qi, chunk.crop_idx] = _chunk_counts(
                sq_all[:, part].reshape(len(q), k, m),
                backward_ok[part].reshape(k, m), e1[part].reshape(k, m), chunk, ratio,
            )
            offset += k * m
    return scores
