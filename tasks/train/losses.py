"""Per-pair CrossIA / SimView loss; one formula serves robot pairs and cross pairs."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


def negative_cosine(p: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """D(p, z) = -cos(p, stopgrad(z)), one value per row."""
    return -F.cosine_similarity(p, z.detach(), dim=1)


@dataclass(frozen=True)
class PairLoss:
    total: torch.Tensor
    sim: torch.Tensor
    ce: torch.Tensor


def pair_loss(
    p1: torch.Tensor,
    p2: torch.Tensor,
    z1: torch.Tensor,
    z2: torch.Tensor,
    logits1: torch.Tensor,
    logits2: torch.Tensor,
    labels: torch.Tensor,
) -> PairLoss:
    """1/2 [D(p1, z2) + D(p2, z1)] + 1/2 [CE(c(f(x1)), y) + CE(c(f(x2)), y)], averaged over pairs.

    The paper writes a sum over the batch's pairs; the mean keeps "lr 0.1 at batch 32" meaningful
    under linear lr scaling. Both views get the classifier gradient (the authors' code detaches
    the second one; the paper's equation does not).
    """
    sim = 0.5 * (negative_cosine(p1, z2) + negative_cosine(p2, z1)).mean()
    ce = 0.5 * (F.cross_entropy(logits1, labels) + F.cross_entropy(logits2, labels))
    return PairLoss(total=sim + ce, sim=sim, ce=ce)
