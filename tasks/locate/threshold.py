"""The "in the map" decision: accept the best instance when its score reaches a threshold.

The threshold maximises Youden's J (true-positive rate minus false-positive rate) on best scores
of queries whose object is in the map (present) against best scores with the object's instance
removed (absent). J weighs both errors equally whatever the class sizes, and the threshold is put
half way between neighbouring scores, in the middle of the best plateau when J ties.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]
RULE = "youden_j/midpoint/v1"


def _rate_at_or_above(sorted_scores: NDArray[np.float64], cuts: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
    below = np.searchsorted(sorted_scores, cuts, side="left")
    return np.asarray(1.0 - below / len(sorted_scores), dtype=np.float64)


def choose_threshold(present: F32, absent: F32) -> float:
    if len(present) == 0 or len(absent) == 0:
        raise ValueError("a threshold needs present and absent scores")
    p = np.sort(np.asarray(present, np.float64))
    a = np.sort(np.asarray(absent, np.float64))
    values = np.unique(np.concatenate([p, a]))
    cuts = np.concatenate([[values[0] - 1e-6], (values[:-1] + values[1:]) / 2,
                           [values[-1] + 1e-6]])
    j = _rate_at_or_above(p, cuts) - _rate_at_or_above(a, cuts)
    best = np.flatnonzero(j >= j.max() - 1e-12)
    return float(cuts[best[len(best) // 2]])


@dataclass(frozen=True)
class DecisionRates:
    """Quality of "in the map" decisions; None where a ratio has nothing to divide by."""

    precision: float | None  # of "in the map" answers, the share that were in the map
    recall: float | None  # of objects in the map, the share answered "in the map"
    absent_precision: float | None  # of "not in the map" answers, the share that were absent
    absent_recall: float | None  # of absent objects, the share answered "not in the map"
    n_in_map: int
    n_not_in_map: int


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def decision_rates(present: F32, absent: F32, threshold: float) -> DecisionRates:
    tp = int(np.sum(present >= threshold))
    fp = int(np.sum(absent >= threshold))
    tn = len(absent) - fp
    fn = len(present) - tp
    return DecisionRates(
        precision=_ratio(tp, tp + fp), recall=_ratio(tp, len(present)),
        absent_precision=_ratio(tn, tn + fn), absent_recall=_ratio(tn, len(absent)),
        n_in_map=len(present), n_not_in_map=len(absent),
    )
