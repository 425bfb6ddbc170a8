"""Pair each RGB stamp with the nearest depth stamp within a tolerance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pair:
    rgb_index: int
    rgb_stamp_ns: int
    depth_index: int
    depth_stamp_ns: int


def pair_nearest(
    rgb: list[tuple[int, int]], depth: list[tuple[int, int]], tolerance_ns: int
) -> tuple[list[Pair], list[int]]:
    """Pairs for the (stamp, index) RGB entries that have a depth entry within tolerance, and
    the stamps of those that have none. ``depth`` must be sorted by stamp."""
    d_stamps = np.asarray([s for s, _ in depth], dtype=np.int64)
    pairs, unmatched = [], []
    for stamp, index in rgb:
        i = int(np.searchsorted(d_stamps, stamp))
        near = [j for j in (i - 1, i) if 0 <= j < len(d_stamps)]
        j = min(near, key=lambda k: abs(int(d_stamps[k]) - stamp)) if near else -1
        if j >= 0 and abs(int(d_stamps[j]) - stamp) <= tolerance_ns:
            pairs.append(Pair(index, stamp, depth[j][1], depth[j][0]))
        else:
            unmatched.append(stamp)
    return pairs, unmatched


def first_frames(
    pairs: list[Pair], unmatched: list[int], max_frames: int | None
) -> tuple[list[Pair], int]:
    """The first ``max_frames`` pairs, and how many unmatched RGB stamps lie among them (all of
    them when there is no limit)."""
    if max_frames is None or len(pairs) <= max_frames:
        return pairs, len(unmatched)
    kept = pairs[:max_frames]
    return kept, sum(1 for s in unmatched if s <= kept[-1].rgb_stamp_ns)
