"""Map instances against ground-truth objects by voxel overlap."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.association import greedy_one_to_one
from tasks.mapping.voxel_keys import pack


def match_instances(
    map_voxels_ijk: NDArray[np.integer],
    map_ids: NDArray[np.integer],
    gt_voxels_ijk: NDArray[np.integer],
    gt_ids: NDArray[np.integer],
    voxel_size: float,
    min_iou: float = 0.1,
    min_extent_m: float = 0.0,
) -> dict[str, Any]:
    """One-to-one matching by voxel IoU (best first, at least min_iou).

    Ground-truth objects whose largest box side is under min_extent_m are left out of recall,
    and map instances matched to them are left out of precision. Returns precision, recall,
    mean_iou (over counted matches) and matches: list of (map_id, gt_id, iou), counted ones only.
    """
    map_keys, map_lab = _unique_labelled(map_voxels_ijk, map_ids)
    gt_keys, gt_lab = _unique_labelled(gt_voxels_ijk, gt_ids)
    map_sizes = dict(zip(*np.unique(map_lab, return_counts=True), strict=True))
    gt_sizes = dict(zip(*np.unique(gt_lab, return_counts=True), strict=True))

    common, mi, gi = np.intersect1d(map_keys, gt_keys, assume_unique=True, return_indices=True)
    pair_codes, inter = (
        np.unique(np.column_stack([map_lab[mi], gt_lab[gi]]), axis=0, return_counts=True)
        if len(common)
        else (np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.int64))
    )
    ious = np.array(
        [n / (map_sizes[a] + gt_sizes[b] - n) for (a, b), n in zip(pair_codes, inter, strict=True)],
        dtype=np.float64,
    )
    pairs = greedy_one_to_one(pair_codes[:, 0], pair_codes[:, 1], ious, min_iou)
    iou_of = {(int(a), int(b)): float(x) for (a, b), x in zip(pair_codes, ious, strict=True)}

    ignored = {g for g in gt_sizes if _extent(gt_voxels_ijk, gt_ids, g, voxel_size) < min_extent_m}
    counted = [(m, g, iou_of[(m, g)]) for m, g in sorted(pairs.items()) if g not in ignored]
    n_map = len(map_sizes) - sum(1 for g in pairs.values() if g in ignored)
    n_gt = len(gt_sizes) - len(ignored)
    return {
        "precision": len(counted) / n_map if n_map else 0.0,
        "recall": len(counted) / n_gt if n_gt else 0.0,
        "mean_iou": float(np.mean([c[2] for c in counted])) if counted else 0.0,
        "matches": counted,
    }


def _unique_labelled(
    ijk: NDArray[np.integer], ids: NDArray[np.integer]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Keys and labels with each voxel once (the first label given for it wins)."""
    keys = pack(np.asarray(ijk))
    uniq, first = np.unique(keys, return_index=True)
    return uniq, np.asarray(ids, dtype=np.int64)[first]


def _extent(
    ijk: NDArray[np.integer], ids: NDArray[np.integer], gt: int, voxel_size: float
) -> float:
    pts = np.asarray(ijk)[np.asarray(ids) == gt]
    return float((pts.max(axis=0) - pts.min(axis=0) + 1).max() * voxel_size)
