"""Which two images form each training pair.

Policy (the paper's text, not the authors' script): every robot crop is the anchor of exactly
one pair per epoch. If its instance has training photos, the partner is a random photo of it
with probability p_cross (a cross pair); otherwise the partner is a random *different* robot
crop of the same instance (a robot pair), or the crop itself, augmented independently, when the
instance has a single crop. The authors' script uses p_cross = 1, so instances with photos never
get robot pairs; SimView is p_cross = 0.

With photo anchors every training photo also anchors one cross pair per epoch, partnered with a
random robot crop of its instance. Crop anchors alone give an object as many cross pairs as the
map cut crops of it, so a target seen in one or two frames was barely trained across domains;
photo anchors give every target the same number of cross pairs on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Pairs:
    """Indices into the image pool: robot crops first, then photos."""

    first: torch.Tensor
    second: torch.Tensor
    labels: torch.Tensor

    def __len__(self) -> int:
        return len(self.first)

    def batches(self, batch_size: int) -> list[Pairs]:
        """Consecutive slices of near-equal size, none under batch_size when there are that many
        pairs: the remainder is spread over the slices instead of trailing as a small batch,
        whose BatchNorm statistics over a few pairs gave gradients 50-200x the usual and threw
        a demo-world training off at the end of its first epoch (a trailing 2-pair batch)."""
        if len(self) < 2:
            return []
        n = max(1, len(self) // batch_size)
        return [
            Pairs(first, second, labels)
            for first, second, labels in zip(
                torch.tensor_split(self.first, n),
                torch.tensor_split(self.second, n),
                torch.tensor_split(self.labels, n),
                strict=True,
            )
        ]


def _members(labels: torch.Tensor, n_classes: int, offset: int = 0) -> list[torch.Tensor]:
    return [torch.nonzero(labels == c).flatten() + offset for c in range(n_classes)]


def _member(members: torch.Tensor, u: float | torch.Tensor) -> torch.Tensor:
    """The member that a uniform draw u in [0, 1) picks."""
    return members[int(u * len(members))]


def epoch_pairs(
    crop_labels: torch.Tensor,
    photo_labels: torch.Tensor,
    n_classes: int,
    p_cross: float,
    generator: torch.Generator,
    photo_anchors: bool = False,
) -> Pairs:
    n_crops = len(crop_labels)
    crops_of = _members(crop_labels, n_classes)
    photos_of = _members(photo_labels, n_classes, offset=n_crops)
    anchors = torch.randperm(n_crops, generator=generator)
    draws = torch.rand(n_crops, generator=generator)
    picks = torch.rand(n_crops, generator=generator)
    partners = torch.empty_like(anchors)
    for i, a in enumerate(anchors.tolist()):
        y = int(crop_labels[a])
        photos = photos_of[y]
        if len(photos) and draws[i] < p_cross:
            partners[i] = _member(photos, picks[i])
            continue
        crops = crops_of[y]
        if len(crops) == 1:
            partners[i] = a
            continue
        others = crops[crops != a]
        partners[i] = _member(others, picks[i])
    labels = crop_labels[anchors]
    if not photo_anchors or not len(photo_labels):
        return Pairs(anchors, partners, labels)
    # each photo also anchors one cross pair with a random robot crop of its instance
    photo_idx = torch.arange(len(photo_labels)) + n_crops
    photo_picks = torch.rand(len(photo_labels), generator=generator)
    photo_partners = torch.stack(
        [
            _member(crops_of[y], u)
            for y, u in zip(photo_labels.tolist(), photo_picks.tolist(), strict=True)
        ]
    )
    order = torch.randperm(n_crops + len(photo_labels), generator=generator)
    return Pairs(
        torch.cat([anchors, photo_idx])[order],
        torch.cat([partners, photo_partners])[order],
        torch.cat([labels, photo_labels])[order],
    )
