"""Matching map instances to ground-truth objects: strict voxel IoU and the one-voxel tolerance."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.evaluate import match_instances


def plate(x0: int, y0: int, side: int, z: int = 0) -> NDArray[np.int64]:
    """A one-voxel-thick square surface, like the seen top of an object."""
    return np.array([(x0 + i, y0 + j, z) for i in range(side) for j in range(side)], np.int64)


def brute_force_iou(m: NDArray[np.int64], g: NDArray[np.int64], t: int) -> float:
    cube = list(itertools.product(range(-t, t + 1), repeat=3))
    near = {tuple(int(v) for v in p + d) for p in g for d in cube}
    near_m = {tuple(int(v) for v in p + d) for p in m for d in cube}
    ms, gs = {tuple(int(v) for v in p) for p in m}, {tuple(int(v) for v in p) for p in g}
    inter = min(len(ms & near), len(gs & near_m))
    return inter / (len(ms) + len(gs) - inter)


def first_label(
    ijk: NDArray[np.int64], ids: NDArray[np.int64]
) -> dict[tuple[int, ...], int]:
    """Each voxel with the first label given for it, as match_instances counts them."""
    out: dict[tuple[int, ...], int] = {}
    for p, i in zip(ijk.tolist(), ids.tolist(), strict=True):
        out.setdefault(tuple(p), int(i))
    return out


def test_surface_one_voxel_off_matches_only_with_tolerance() -> None:
    gt = plate(0, 0, 6)
    shifted = gt + np.array([0, 0, 1])
    ids = np.ones(len(gt), np.int64)
    strict = match_instances(shifted, ids, gt, ids * 7, 0.02)
    near = match_instances(shifted, ids, gt, ids * 7, 0.02, tolerance_voxels=1)
    assert strict["matches"] == [] and strict["recall"] == 0.0
    assert near["matches"] == [(1, 7, 1.0)]


def test_tolerance_does_not_let_a_large_instance_claim_a_small_object() -> None:
    big = np.concatenate([plate(0, 0, 20, z) for z in range(3)])
    small = plate(5, 5, 2, 1)
    out = match_instances(
        big, np.ones(len(big), np.int64), small, np.full(len(small), 3, np.int64), 0.02,
        min_iou=0.0, tolerance_voxels=1,
    )
    # All 4 object voxels lie near the instance, but only 4 of its 1200 voxels can count.
    assert out["matches"][0][2] == 4 / 1200


def test_tolerant_iou_equals_brute_force_on_random_sets() -> None:
    rng = np.random.default_rng(3)
    m_ijk = rng.integers(0, 8, (60, 3))
    g_ijk = rng.integers(0, 8, (50, 3))
    m_ids = rng.integers(1, 4, 60)
    g_ids = rng.integers(10, 13, 50)
    out = match_instances(m_ijk, m_ids, g_ijk, g_ids, 0.02, min_iou=0.0, tolerance_voxels=1)
    first_m = first_label(m_ijk, m_ids)
    first_g = first_label(g_ijk, g_ids)
    assert out["matches"]
    for m, g, iou in out["matches"]:
        mm = np.array([p for p, i in first_m.items() if i == m])
        gg = np.array([p for p, i in first_g.items() if i == g])
        assert abs(iou - brute_force_iou(mm, gg, 1)) < 1e-12
