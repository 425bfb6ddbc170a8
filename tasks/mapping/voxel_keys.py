"""Integer voxel indices <-> single int64 keys, so voxel sets can be sorted and searched.

Each axis gets an 18-bit field (indices in [-2**17, 2**17)); three 21-bit fields would need 63
bits plus sign handling and overflowed int64 in practice. At 2 cm this spans +-2.6 km.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
F64 = NDArray[np.float64]

FIELD_BITS = 18
_OFFSET = 1 << (FIELD_BITS - 1)
_MASK = (1 << FIELD_BITS) - 1


def voxel_indices(points: NDArray[np.floating], voxel_size: float) -> I32:
    return np.floor(np.asarray(points) / voxel_size).astype(np.int32)


def pack(ijk: NDArray[np.integer]) -> I64:
    shifted = ijk.astype(np.int64) + _OFFSET
    if shifted.size and (shifted.min() < 0 or shifted.max() > _MASK):
        raise ValueError(f"voxel index outside the {FIELD_BITS}-bit key range")
    return (shifted[:, 0] << (2 * FIELD_BITS)) | (shifted[:, 1] << FIELD_BITS) | shifted[:, 2]


def unpack(keys: I64) -> I32:
    out = np.empty((len(keys), 3), dtype=np.int64)
    out[:, 0] = keys >> (2 * FIELD_BITS)
    out[:, 1] = (keys >> FIELD_BITS) & _MASK
    out[:, 2] = keys & _MASK
    return (out - _OFFSET).astype(np.int32)


def voxel_centres(ijk: NDArray[np.integer], voxel_size: float) -> F64:
    return (ijk.astype(np.float64) + 0.5) * voxel_size


def unique_sorted(keys: I64) -> tuple[I64, I64]:
    """Distinct keys, ascending, with their counts; sort-based, which beats np.unique's hashing
    at the sizes a frame produces."""
    if len(keys) == 0:
        return keys.copy(), np.empty(0, dtype=np.int64)
    s = np.sort(keys)
    first = np.empty(len(s), dtype=bool)
    first[0] = True
    np.not_equal(s[1:], s[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    return s[starts], np.diff(starts, append=len(s))


#: Below this many keys a lookup searches them as given (sorting them first does not pay).
_SORT_QUERIES_FROM = 1024


def lookup(sorted_keys: I64, keys: I64, ascending: bool = False) -> I64:
    """Position of each key in sorted_keys, or -1 where absent; ``ascending``: the keys are
    known to be in ascending order (repeats allowed)."""
    if len(sorted_keys) == 0:
        return np.full(len(keys), -1, dtype=np.int64)
    found = np.searchsorted(sorted_keys, keys) if ascending else _searchsorted(sorted_keys, keys)
    pos = np.minimum(found, len(sorted_keys) - 1)
    return np.where(sorted_keys[pos] == keys, pos, -1).astype(np.int64)


def _searchsorted(sorted_keys: I64, keys: I64) -> NDArray[np.intp]:
    """np.searchsorted, with many keys searched in ascending order: numpy finds ascending keys
    2-3x faster than a frame's tens of thousands of unordered ones, the sort included."""
    if len(keys) < _SORT_QUERIES_FROM:
        return np.searchsorted(sorted_keys, keys)
    order = np.argsort(keys)
    out = np.empty(len(keys), dtype=np.intp)
    out[order] = np.searchsorted(sorted_keys, keys[order])
    return out


def label_boxes(keys: I64, labels: NDArray[np.integer]) -> tuple[I64, I64, I64, I64]:
    """Per distinct label (ascending): the label, its voxel count, and the lowest and highest
    voxel index of its voxels on each axis (int64 K x 3)."""
    if len(labels) == 0:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty, np.empty((0, 3), np.int64), np.empty((0, 3), np.int64)
    order = np.argsort(labels, kind="stable")
    grouped = np.asarray(labels)[order].astype(np.int64)
    starts = np.flatnonzero(np.r_[True, grouped[1:] != grouped[:-1]])
    ijk = unpack(keys[order]).astype(np.int64)
    counts = np.diff(np.r_[starts, len(grouped)])
    lo = np.minimum.reduceat(ijk, starts, axis=0)
    hi = np.maximum.reduceat(ijk, starts, axis=0)
    return grouped[starts], counts, lo, hi


def connected_clusters(keys: I64, groups: NDArray[np.integer], gap: int = 1) -> I64:
    """Cluster id of each voxel: voxels of the same group within ``gap`` voxels of each other
    (26-neighbourhood for gap 1) share a cluster; ids are the smallest member index.

    ``keys`` must be sorted and unique."""
    n = len(keys)
    parent = np.arange(n, dtype=np.int64)
    if n == 0:
        return parent
    ijk = unpack(keys)
    r = range(-gap, gap + 1)
    offsets = [(a, b, c) for a in r for b in r for c in r if (a, b, c) > (0, 0, 0)]
    pairs_a: list[I64] = []
    pairs_b: list[I64] = []
    for off in offsets:
        found = lookup(keys, pack(ijk + np.array(off, dtype=np.int32)))
        ok = found >= 0
        src = np.flatnonzero(ok)
        dst = found[ok]
        same = groups[src] == groups[dst]
        pairs_a.append(src[same])
        pairs_b.append(dst[same])
    a = np.concatenate(pairs_a)
    b = np.concatenate(pairs_b)
    while True:  # min-label propagation over the neighbour pairs until stable
        low = np.minimum(parent[a], parent[b])
        before = parent.copy()
        np.minimum.at(parent, a, low)
        np.minimum.at(parent, b, low)
        parent = parent[parent]
        if np.array_equal(parent, before):
            return parent
