"""Matching a rebuilt map's instances to the previous map version's, so instance ids persist.

First by 3D overlap: the IoU of two instances' voxel sets on a common grid a little coarser than
the map's (an object that shifted by a voxel or two still overlaps itself), paired one-to-one
best first, colour similarity breaking near ties. Then the pairs still unmatched by colour alone
(objects that moved), gated by centroid distance. Matched instances keep the previous id; the
others get fresh ids above any used before, so an id never names two different objects.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.association import greedy_one_to_one
from tasks.mapping.voxel_keys import pack, voxel_centres, voxel_indices

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class MapInstances:
    """One map version's instances: their voxels (indices at ``voxel_size`` and instance id per
    voxel), centroids, and colour histograms where the instance was seen in colour."""

    voxel_size: float
    ijk: I32
    voxel_ids: I32
    centroids: Mapping[int, tuple[float, float, float]]
    histograms: Mapping[int, F32] = field(default_factory=dict)


@dataclass(frozen=True)
class MatchConfig:
    overlap_cell: float = 0.04  # metres; grid the voxel sets are compared on (>= voxel sizes)
    min_iou: float = 0.2  # overlap that pairs two instances
    appearance_weight: float = 0.1  # colour similarity added to the IoU when ranking pairs
    # Pairing by colour alone: many objects of a home share colours (on a 7-Scenes kitchen log
    # 11 of 190 instance pairs within 1 m have a histogram intersection >= 0.7, none with all
    # three gates below), so it also wants a similar size and a short move.
    max_centroid_distance: float = 0.75  # metres; how far an object may move and be recognised
    min_similarity: float = 0.85  # histogram intersection
    min_size_ratio: float = 0.5  # smaller / larger voxel count


@dataclass(frozen=True)
class InstanceMatch:
    status: str  # 'matched' | 'new' | 'gone'
    instance_id: int | None  # stable id in the new map (None when gone)
    built_id: int | None  # id the map build gave it (None when gone)
    previous_id: int | None  # id in the previous map (None when new)
    overlap_iou: float | None
    appearance: float | None  # histogram intersection, when both were seen in colour


@dataclass(frozen=True)
class Relabelling:
    stable_ids: dict[int, int]  # id the map build gave -> stable id
    matches: list[InstanceMatch]  # new map's instances by stable id, then the gone ones

    @property
    def gone(self) -> list[int]:
        return [m.previous_id for m in self.matches if m.status == "gone" and m.previous_id]

    def counts(self) -> dict[str, int]:
        c = Counter(m.status for m in self.matches)
        return {s: c[s] for s in ("matched", "new", "gone")}


def histogram_similarity(a: F32, b: F32) -> float:
    """Intersection of two L1-normalised histograms: 1 identical, 0 disjoint."""
    return float(np.minimum(a, b).sum())


def _cells(m: MapInstances, cell: float) -> tuple[I64, I32]:
    """Distinct (cell key, instance id) pairs of the map's voxels on a grid of ``cell`` metres."""
    keys = pack(voxel_indices(voxel_centres(m.ijk, m.voxel_size), cell))
    pairs = np.unique(np.column_stack([keys, m.voxel_ids.astype(np.int64)]), axis=0)
    return pairs[:, 0], pairs[:, 1].astype(np.int32)


def overlap_ious(previous: MapInstances, new: MapInstances, cell: float) -> tuple[I32, I32, F64]:
    """(new id, previous id, IoU) of every pair of instances sharing a cell."""
    cell = max(cell, previous.voxel_size, new.voxel_size)
    p_keys, p_ids = _cells(previous, cell)
    n_keys, n_ids = _cells(new, cell)
    lo = np.searchsorted(p_keys, n_keys, side="left")
    hi = np.searchsorted(p_keys, n_keys, side="right")
    n_hits = hi - lo
    total = int(n_hits.sum())
    if total == 0:
        return np.empty(0, np.int32), np.empty(0, np.int32), np.empty(0, np.float64)
    new_at = np.repeat(np.arange(len(n_keys)), n_hits)
    first = np.cumsum(n_hits) - n_hits
    prev_at = np.repeat(lo - first, n_hits) + np.arange(total)
    width = np.int64(int(p_ids.max()) + 1)
    codes, inter = np.unique(n_ids[new_at] * width + p_ids[prev_at], return_counts=True)
    pair_new, pair_prev = (codes // width).astype(np.int32), (codes % width).astype(np.int32)
    new_ids, new_size = np.unique(n_ids, return_counts=True)
    prev_ids, prev_size = np.unique(p_ids, return_counts=True)
    union = (
        new_size[np.searchsorted(new_ids, pair_new)]
        + prev_size[np.searchsorted(prev_ids, pair_prev)]
        - inter
    )
    return pair_new, pair_prev, inter / union


def _similarity(
    previous: MapInstances, new: MapInstances, new_id: int, prev_id: int
) -> float | None:
    a, b = new.histograms.get(new_id), previous.histograms.get(prev_id)
    return None if a is None or b is None else histogram_similarity(a, b)


def match_instances(
    previous: MapInstances | None,
    new: MapInstances,
    max_used_id: int,
    config: MatchConfig | None = None,
) -> Relabelling:
    """One-to-one matching of ``new``'s instances to ``previous``'s; unmatched new instances get
    ids above ``max_used_id`` (and above every previous id) in the order of their built ids."""
    cfg = config or MatchConfig()
    new_ids = sorted(new.centroids)
    pairs: dict[int, tuple[int, float, float | None]] = {}  # new -> (previous, iou, appearance)
    ious: dict[tuple[int, int], float] = {}
    if previous is not None:
        pair_new, pair_prev, iou = overlap_ious(previous, new, cfg.overlap_cell)
        ious = {
            (int(a), int(b)): float(s) for a, b, s in zip(pair_new, pair_prev, iou, strict=True)
        }
        keep = iou >= cfg.min_iou
        rows, cols = pair_new[keep], pair_prev[keep]
        sims = [_similarity(previous, new, int(a), int(b)) for a, b in zip(rows, cols, strict=True)]
        scores = iou[keep] + cfg.appearance_weight * np.array([s or 0.0 for s in sims])
        for a, b in greedy_one_to_one(rows, cols, scores, 0.0).items():
            pairs[a] = (b, ious[(a, b)], _similarity(previous, new, a, b))
        pairs.update(_match_by_appearance(previous, new, pairs, ious, cfg))
    prev_ids = sorted(previous.centroids) if previous is not None else []
    next_id = max([max_used_id, *prev_ids]) + 1
    stable: dict[int, int] = {}
    matches: list[InstanceMatch] = []
    for built in new_ids:
        if built in pairs:
            prev, iou_v, sim = pairs[built]
            stable[built] = prev
            matches.append(InstanceMatch("matched", prev, built, prev, iou_v, sim))
        else:
            stable[built] = next_id
            matches.append(InstanceMatch("new", next_id, built, None, None, None))
            next_id += 1
    matches.sort(key=lambda m: m.instance_id or 0)
    taken = {p for p, _, _ in pairs.values()}
    gone = [p for p in prev_ids if p not in taken]
    matches += [InstanceMatch("gone", None, None, p, None, None) for p in gone]
    return Relabelling(stable, matches)


def _match_by_appearance(
    previous: MapInstances,
    new: MapInstances,
    pairs: Mapping[int, tuple[int, float, float | None]],
    ious: Mapping[tuple[int, int], float],
    cfg: MatchConfig,
) -> dict[int, tuple[int, float, float | None]]:
    """Pairs of still unmatched instances that look alike and lie close enough."""
    taken = {p for p, _, _ in pairs.values()}
    free_new = [i for i in sorted(new.centroids) if i not in pairs and i in new.histograms]
    free_prev = [
        i for i in sorted(previous.centroids) if i not in taken and i in previous.histograms
    ]
    new_size, prev_size = _sizes(new), _sizes(previous)
    rows, cols, scores = [], [], []
    for a in free_new:
        for b in free_prev:
            gap = np.subtract(new.centroids[a], previous.centroids[b])
            if float(np.linalg.norm(gap)) > cfg.max_centroid_distance:
                continue
            small, large = sorted((new_size.get(a, 0), prev_size.get(b, 0)))
            if small < cfg.min_size_ratio * large:
                continue
            sim = histogram_similarity(new.histograms[a], previous.histograms[b])
            if sim >= cfg.min_similarity:
                rows.append(a)
                cols.append(b)
                scores.append(sim)
    chosen = greedy_one_to_one(
        np.array(rows, np.int32), np.array(cols, np.int32), np.array(scores), cfg.min_similarity
    )
    return {
        a: (b, ious.get((a, b), 0.0), _similarity(previous, new, a, b)) for a, b in chosen.items()
    }


def _sizes(m: MapInstances) -> dict[int, int]:
    ids, counts = np.unique(m.voxel_ids, return_counts=True)
    return {int(i): int(n) for i, n in zip(ids, counts, strict=True)}
