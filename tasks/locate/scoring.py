"""Instance scores from crop similarities (method.md section 4): an instance scores the best of
its crops."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]
I32 = NDArray[np.int32]


@dataclass(frozen=True)
class InstanceScores:
    instance_ids: I32  # sorted, one per column of scores
    scores: F32  # n_queries x n_instances

    def column_of(self, instance_id: int) -> int | None:
        col = int(np.searchsorted(self.instance_ids, instance_id))
        found = col < len(self.instance_ids) and self.instance_ids[col] == instance_id
        return col if found else None


def instance_scores(sim: F32, crop_instance: I32) -> InstanceScores:
    """Per query and instance, the max cosine over the instance's crops (sim: queries x crops)."""
    if sim.ndim != 2 or sim.shape[1] != len(crop_instance) or len(crop_instance) == 0:
        raise ValueError(f"sim of shape {sim.shape} does not fit {len(crop_instance)} crops")
    order = np.argsort(crop_instance, kind="stable")
    ids, starts = np.unique(crop_instance[order], return_index=True)
    scores = np.maximum.reduceat(sim[:, order], starts, axis=1)
    return InstanceScores(ids.astype(np.int32), scores.astype(np.float32))


def best_excluding(scores: InstanceScores, excluded: I32) -> F32:
    """Each query's best score once its own excluded instance is removed from the candidates:
    the score an object that is not in the map would get."""
    masked = scores.scores.copy()
    for row, instance_id in enumerate(excluded.tolist()):
        col = scores.column_of(instance_id)
        if col is not None:
            masked[row, col] = -np.inf
    return np.asarray(masked.max(axis=1), dtype=np.float32)


def ranked(ids: I32, scores: F32, k: int) -> list[tuple[int, float]]:
    """The k best (instance id, score) of one query, best first; ties go to the lower id."""
    order = np.lexsort((ids, -scores))[:k]
    return [(int(ids[i]), float(scores[i])) for i in order]
