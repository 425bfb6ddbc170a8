"""Joining instances whose voxels touch: the pieces an object falls into when every frame cuts it
at the same depth step (a doll's head above its body, a bowl's rim apart from its base).

Two instances touch when voxels of one lie within one voxel (26-neighbourhood) of the other's.
Their contact is the number of voxels of each lying next to the other, summed; relative to the
smaller instance it says how much of that instance borders the other. Pairs are joined from the
largest relative contact down, as long as the joined instance stays within the object size
limit, so pieces of furniture do not chain into a table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.voxel_keys import label_boxes, lookup, pack, unpack

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]

_STEPS = (-1, 0, 1)
_NEIGHBOURS = np.array(
    [(a, b, c) for a in _STEPS for b in _STEPS for c in _STEPS if (a, b, c) != (0, 0, 0)],
    dtype=np.int32,
)


@dataclass(frozen=True)
class Contact:
    first: int
    second: int
    voxels: int
    """Voxels of ``first`` next to ``second`` plus voxels of ``second`` next to ``first``."""


def contacts(keys: I64, labels: I32) -> list[Contact]:
    """Every pair of distinct labels (> 0) whose voxels touch; ``keys`` sorted and unique."""
    if len(keys) == 0:
        return []
    ijk = unpack(keys)
    own: list[I64] = []
    other: list[I64] = []
    for step in _NEIGHBOURS:
        found = lookup(keys, pack(ijk + step))
        at = np.flatnonzero(found >= 0)
        nb = labels[found[at]]
        differ = (nb != labels[at]) & (nb > 0) & (labels[at] > 0)
        own.append(at[differ])
        other.append(nb[differ].astype(np.int64))
    voxel = np.concatenate(own)
    neighbour = np.concatenate(other)
    # Each voxel counts once per neighbouring label, however many of its neighbours carry it.
    pairs = np.unique(np.column_stack([voxel, neighbour]), axis=0)
    directed, counts = np.unique(
        np.column_stack([labels[pairs[:, 0]].astype(np.int64), pairs[:, 1]]),
        axis=0,
        return_counts=True,
    )
    total: dict[tuple[int, int], int] = {}
    for (a, b), n in zip(directed.tolist(), counts.tolist(), strict=True):
        key = (min(a, b), max(a, b))
        total[key] = total.get(key, 0) + int(n)
    return [Contact(a, b, n) for (a, b), n in sorted(total.items())]


def touching_groups(
    keys: I64, labels: I32, min_contact: float, max_side_voxels: int
) -> dict[int, int]:
    """Label -> the label it joins (itself when it stays alone): pairs whose contact is at least
    ``min_contact`` times the smaller instance's voxel count are joined, best first, unless the
    joined bounding box would exceed ``max_side_voxels`` on a side. The larger instance's label
    survives a join (the lower label on equal sizes)."""
    inside = labels > 0
    ids, counts, lows, highs = label_boxes(keys[inside], labels[inside])
    size = dict(zip(ids.tolist(), counts.tolist(), strict=True))
    lo: dict[int, I64] = dict(zip(ids.tolist(), lows, strict=True))
    hi: dict[int, I64] = dict(zip(ids.tolist(), highs, strict=True))
    ranked = sorted(
        (c for c in contacts(keys, labels)
         if c.voxels >= min_contact * min(size[c.first], size[c.second])),
        key=lambda c: (-c.voxels / min(size[c.first], size[c.second]), c.first, c.second),
    )
    parent = {inst: inst for inst in size}

    def root(inst: int) -> int:
        while parent[inst] != inst:
            inst = parent[inst]
        return inst

    for c in ranked:
        a, b = root(c.first), root(c.second)
        if a == b:
            continue
        low, high = np.minimum(lo[a], lo[b]), np.maximum(hi[a], hi[b])
        if int((high - low).max()) + 1 > max_side_voxels:
            continue
        keep, drop = (a, b) if (size[a], -a) >= (size[b], -b) else (b, a)
        parent[drop] = keep
        size[keep] += size[drop]
        lo[keep], hi[keep] = low, high
    return {inst: root(inst) for inst in parent}
