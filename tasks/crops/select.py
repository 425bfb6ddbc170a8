"""Keeping the most useful crops of each instance: large visible area, sharp frame."""

from __future__ import annotations

import math
from collections import defaultdict

from tasks.crops.boxes import CropBox


def crop_score(visible_px: int, blur_score: float, sharp_score: float = 600.0) -> float:
    """log visible area, scaled down for frames blurrier than sharp_score (variance of the
    Laplacian, higher is sharper); frames at or above sharp_score count as fully sharp."""
    sharpness = min(max(blur_score, 0.0) / sharp_score, 1.0)
    return math.log1p(visible_px) * (0.5 + 0.5 * sharpness)


def select_best(crops: list[tuple[CropBox, float]], n: int) -> list[tuple[CropBox, float]]:
    """The n best (box, blur score) pairs of each instance by crop_score, ties kept in input
    order; the result is grouped by ascending instance id, best first within each."""
    by_instance: dict[int, list[tuple[int, CropBox, float]]] = defaultdict(list)
    for k, (box, blur) in enumerate(crops):
        by_instance[box.instance_id].append((k, box, blur))
    out: list[tuple[CropBox, float]] = []
    for inst in sorted(by_instance):
        ranked = sorted(by_instance[inst], key=lambda e: (-crop_score(e[1].visible_px, e[2]), e[0]))
        out.extend((box, blur) for _, box, blur in ranked[:n])
    return out
