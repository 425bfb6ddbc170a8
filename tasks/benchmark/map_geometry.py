"""The map's instance labels graded on its own geometry, as benchmarks of labelled reconstructions
do: the reference is the world's object masks fused by the same map stage on the same poses, so
both sides share every surface the depth and the poses produced, and only the instance labels
(segmentation, association across frames, votes) differ. Strict voxel equality against the
world's true surface also counts depth noise and pose error, which no labelling can undo.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tasks.benchmark.ground_truth import (
    LINK_TOLERANCE_VOXELS,
    OBJECT_MIN_EXTENT_M,
    WorldTruth,
    instance_voxels,
    map_from_world,
)
from tasks.mapping.evaluate import match_instances
from tasks.mapping.voxel_keys import lookup, pack


def reference_objects(
    truth: WorldTruth,
    reference: pa.Table,
    poses: pa.Table,
    seen: dict[int, NDArray[np.bool_]],
) -> tuple[NDArray[np.int32], NDArray[np.int32], float]:
    """The reference map's instance voxels, each with the world object its instance stands for:
    the object whose seen surface holds most of the instance's voxels (an object split into two
    instances gets both); instances touching no seen surface are left out."""
    ijk, ids, size = instance_voxels(reference)
    gt_ijk, gt_ids = truth.voxels(size, map_from_world(truth, poses), seen)
    keys, first = np.unique(pack(gt_ijk), return_index=True)
    pos = lookup(keys, pack(ijk))
    on_surface = pos >= 0
    object_of = np.where(on_surface, gt_ids[first[np.maximum(pos, 0)]], -1)
    majority: dict[int, int] = {}
    for inst in np.unique(ids):
        hits = object_of[(ids == inst) & on_surface]
        if hits.size:
            values, counts = np.unique(hits, return_counts=True)
            majority[int(inst)] = int(values[counts.argmax()])
    keep = np.isin(ids, list(majority))
    objects = np.array([majority[int(i)] for i in ids[keep]], dtype=np.int32)
    return ijk[keep], objects, size


def score_on_map_geometry(
    truth: WorldTruth,
    voxels: pa.Table,
    reference: pa.Table,
    poses: pa.Table,
    seen: dict[int, NDArray[np.bool_]],
) -> dict[str, Any]:
    """Instance precision / recall / mean IoU of ``voxels`` against ``reference`` (see
    reference_objects), strict and within one voxel, over objects above 5 cm in the reference;
    object_of_instance (every object, strict matching) is for crop labels."""
    ijk, ids, size = instance_voxels(voxels)
    ref_ijk, ref_objects, _ = reference_objects(truth, reference, poses, seen)
    keys = ("precision", "recall", "mean_iou")
    out: dict[str, Any] = {}
    for name, tolerance in (("strict", 0), ("within_one_voxel", LINK_TOLERANCE_VOXELS)):
        counted = match_instances(
            ijk,
            ids,
            ref_ijk,
            ref_objects,
            size,
            min_extent_m=OBJECT_MIN_EXTENT_M,
            tolerance_voxels=tolerance,
        )
        out[name] = {k: counted[k] for k in keys}
    every = match_instances(ijk, ids, ref_ijk, ref_objects, size)
    out["object_of_instance"] = {int(m): int(g) for m, g, _ in every["matches"]}
    out["n_reference_objects"] = len(np.unique(ref_objects))
    return out
