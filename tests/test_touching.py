"""Joining instances whose voxels touch, on hand-made voxel sets."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.touching import contacts, touching_groups
from tasks.mapping.voxel_keys import pack


def block(lo: tuple[int, int, int], hi: tuple[int, int, int]) -> NDArray[np.int32]:
    """Every voxel index in the box lo..hi (inclusive)."""
    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3).astype(np.int32)


def voxel_set(
    *parts: tuple[int, NDArray[np.int32]],
) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
    keys = np.concatenate([pack(ijk) for _, ijk in parts])
    labels = np.concatenate([np.full(len(ijk), label, np.int32) for label, ijk in parts])
    order = np.argsort(keys)
    return keys[order], labels[order]


def test_contact_counts_the_voxels_of_each_next_to_the_other() -> None:
    body = block((0, 0, 0), (3, 3, 5))  # 4 x 4 x 6
    head = block((1, 1, 6), (2, 2, 7))  # 2 x 2 x 2 on top of it
    keys, labels = voxel_set((1, body), (2, head))
    (c,) = contacts(keys, labels)
    # The head's lower layer (4 voxels) touches the body; of the body's top layer, the 4 x 4
    # voxels all lie within one voxel of the 2 x 2 head footprint.
    assert (c.first, c.second, c.voxels) == (1, 2, 4 + 16)


def test_a_head_on_a_body_joins_it_and_the_larger_label_survives() -> None:
    body = block((0, 0, 0), (3, 3, 5))
    head = block((1, 1, 6), (2, 2, 7))
    far = block((8, 0, 0), (9, 1, 1))  # two voxels of gap: no contact
    keys, labels = voxel_set((5, head), (7, body), (9, far))
    assert touching_groups(keys, labels, 0.3, 18) == {5: 7, 7: 7, 9: 9}
    assert touching_groups(keys[:0], labels[:0], 0.3, 18) == {}


def test_a_corner_contact_below_the_threshold_stays_apart() -> None:
    a = block((0, 0, 0), (5, 5, 5))
    b = block((6, 6, 6), (11, 11, 11))  # touches a only at one corner voxel each
    keys, labels = voxel_set((1, a), (2, b))
    assert contacts(keys, labels)[0].voxels == 2
    assert touching_groups(keys, labels, 0.3, 18) == {1: 1, 2: 2}
    assert touching_groups(keys, labels, 0.0, 18) == {1: 1, 2: 1}


def test_joins_stop_at_the_size_limit() -> None:
    # Three 6-voxel-long pieces in a row, 18 voxels together: a limit of 12 joins only two.
    pieces = [block((6 * k, 0, 0), (6 * k + 5, 2, 2)) for k in range(3)]
    keys, labels = voxel_set(*((k + 1, p) for k, p in enumerate(pieces)))
    assert touching_groups(keys, labels, 0.3, 18) == {1: 1, 2: 1, 3: 1}
    joined = touching_groups(keys, labels, 0.3, 12)
    assert len(set(joined.values())) == 2
    assert joined[1] != joined[3]
