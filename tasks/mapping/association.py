"""Pairing a frame's segments with map instances from how their points fall into labelled voxels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SegmentOverlaps:
    """For each segment its point count, and for each (segment, instance) pair the shared points."""

    segment_ids: I32
    segment_points: I64
    pair_segments: I32
    pair_instances: I32
    pair_fraction: F64  # shared points / the segment's points


def segment_overlaps(point_segments: I32, point_instances: I32) -> SegmentOverlaps:
    """Per point: its segment (> 0) and the map's instance label at its voxel (0 none)."""
    segment_ids, segment_points = np.unique(point_segments, return_counts=True)
    hit = point_instances > 0
    width = np.int64(max(int(point_instances.max(initial=0)), 0) + 1)
    codes = point_segments[hit].astype(np.int64) * width + point_instances[hit]
    pair_codes, pair_points = np.unique(codes, return_counts=True)
    pair_segments = (pair_codes // width).astype(np.int32)
    pair_instances = (pair_codes % width).astype(np.int32)
    totals = segment_points[np.searchsorted(segment_ids, pair_segments)]
    return SegmentOverlaps(
        segment_ids.astype(np.int32),
        segment_points.astype(np.int64),
        pair_segments,
        pair_instances,
        pair_points / totals,
    )


def greedy_one_to_one(
    rows: NDArray[np.integer], cols: NDArray[np.integer], scores: F64, min_score: float
) -> dict[int, int]:
    """Best-first one-to-one pairing; ties go to the lower row, then the lower column id."""
    order = np.lexsort((cols, rows, -scores))
    taken_rows: set[int] = set()
    taken_cols: set[int] = set()
    pairs: dict[int, int] = {}
    for k in order:
        if scores[k] < min_score:
            break
        r, c = int(rows[k]), int(cols[k])
        if r in taken_rows or c in taken_cols:
            continue
        pairs[r] = c
        taken_rows.add(r)
        taken_cols.add(c)
    return pairs


def best_partner(overlaps: SegmentOverlaps, segment: int) -> tuple[int, float]:
    """The instance sharing most of the segment's points (0, 0.0 when none)."""
    sel = np.flatnonzero(overlaps.pair_segments == segment)
    if len(sel) == 0:
        return 0, 0.0
    k = sel[np.argmax(overlaps.pair_fraction[sel])]
    return int(overlaps.pair_instances[k]), float(overlaps.pair_fraction[k])
