"""Which rows of a global batch a rank trains on, and how its loss is weighted.

Every rank draws the same pairs, augmentations and cached copies for the whole global batch (the
same seeded RNG streams as a single process), then keeps a contiguous slice of it. DDP averages
gradients over ranks, so a rank's mean loss is weighted by its share of the rows times the
world size: the averaged gradient is then the gradient of the global batch's mean loss, also
when the slices differ in length by one.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Shard:
    rows: slice
    loss_weight: float
    """Multiplies the rank's mean loss before backward."""
    share: float
    """The rank's part of the global batch's mean loss (logged values; sums to 1 over ranks)."""
    synced: bool
    """Whether BatchNorm statistics are all-reduced: False when every rank holds the whole
    batch (or there is one rank), so its own statistics already are the global ones."""


def shard(n_rows: int, rank: int, world_size: int) -> Shard:
    """A batch with fewer rows than ranks (an epoch's short last batch) goes whole to every
    rank with weight 1: identical gradients average to the same full-batch gradient."""
    if world_size == 1:
        return Shard(slice(0, n_rows), 1.0, 1.0, False)
    if n_rows < world_size:
        return Shard(slice(0, n_rows), 1.0, 1.0 / world_size, False)
    lo, hi = n_rows * rank // world_size, n_rows * (rank + 1) // world_size
    return Shard(slice(lo, hi), (hi - lo) * world_size / n_rows, (hi - lo) / n_rows, True)
