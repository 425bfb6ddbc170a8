"""Map instances against ground-truth objects by voxel overlap."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.association import greedy_one_to_one
from tasks.mapping.voxel_keys import pack, unpack


def match_instances(
    map_voxels_ijk: NDArray[np.integer],
    map_ids: NDArray[np.integer],
    gt_voxels_ijk: NDArray[np.integer],
    gt_ids: NDArray[np.integer],
    voxel_size: float,
    min_iou: float = 0.1,
    min_extent_m: float = 0.0,
    tolerance_voxels: int = 0,
) -> dict[str, Any]:
    """One-to-one matching by voxel IoU (best first, at least min_iou).

    With ``tolerance_voxels`` = t > 0 a voxel of one set overlaps the other set's object when
    that object has a voxel within t voxels of it (in each axis); the intersection of a pair is
    the smaller of the two such counts (map voxels near the object, object voxels near the
    instance), so a surface one voxel off still overlaps but a larger set cannot inflate it.
    Ground-truth objects whose largest box side is under min_extent_m are left out of recall,
    and map instances matched to them are left out of precision. Returns precision, recall,
    mean_iou (over counted matches), matches: list of (map_id, gt_id, iou), counted ones only,
    and objects: the ground-truth ids counted in recall.
    """
    map_keys, map_lab = _unique_labelled(map_voxels_ijk, map_ids)
    gt_keys, gt_lab = _unique_labelled(gt_voxels_ijk, gt_ids)
    map_sizes = dict(zip(*np.unique(map_lab, return_counts=True), strict=True))
    gt_sizes = dict(zip(*np.unique(gt_lab, return_counts=True), strict=True))

    if tolerance_voxels > 0:
        pair_codes, inter = _tolerant_overlaps(map_keys, map_lab, gt_keys, gt_lab, tolerance_voxels)
    else:
        pair_codes, inter = _pair_counts(*_shared(map_keys, map_lab, gt_keys, gt_lab))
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
        "objects": sorted(int(g) for g in gt_sizes if g not in ignored),
    }


def _shared(
    a_keys: NDArray[np.int64], a_lab: NDArray[np.int64], b_keys: NDArray[np.int64],
    b_lab: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Labels (of a, of b) of every voxel both sets hold; b's keys may repeat (one per label)."""
    order = np.argsort(b_keys, kind="stable")
    b_keys, b_lab = b_keys[order], b_lab[order]
    lo = np.searchsorted(b_keys, a_keys, side="left")
    hi = np.searchsorted(b_keys, a_keys, side="right")
    n = hi - lo
    a_idx = np.repeat(np.arange(len(a_keys)), n)
    b_idx = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
    return a_lab[a_idx], b_lab[b_idx]


def _pair_counts(
    first: NDArray[np.int64], second: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    if len(first) == 0:
        return np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.int64)
    pairs, counts = np.unique(np.column_stack([first, second]), axis=0, return_counts=True)
    return pairs.astype(np.int64), counts.astype(np.int64)


def _dilated(
    keys: NDArray[np.int64], labels: NDArray[np.int64], t: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every (voxel, label) within t voxels of a labelled voxel, each pair once."""
    r = np.arange(-t, t + 1)
    offsets = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    ijk = unpack(keys).astype(np.int64)
    grown = pack((ijk[:, None, :] + offsets[None]).reshape(-1, 3))
    pairs = np.unique(np.column_stack([grown, np.repeat(labels, len(offsets))]), axis=0)
    return pairs[:, 0], pairs[:, 1]


def _tolerant_overlaps(
    map_keys: NDArray[np.int64], map_lab: NDArray[np.int64], gt_keys: NDArray[np.int64],
    gt_lab: NDArray[np.int64], t: int,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    pairs, map_near = _pair_counts(*_shared(map_keys, map_lab, *_dilated(gt_keys, gt_lab, t)))
    gt_side, map_side = _shared(gt_keys, gt_lab, *_dilated(map_keys, map_lab, t))
    back_pairs, gt_near = _pair_counts(map_side, gt_side)
    gt_near_of = {(int(a), int(b)): int(n) for (a, b), n in zip(back_pairs, gt_near, strict=True)}
    inter = np.array(
        [min(int(n), gt_near_of.get((int(a), int(b)), 0)) for (a, b), n in zip(pairs, map_near,
                                                                                strict=True)],
        dtype=np.int64,
    )
    return pairs, inter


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
