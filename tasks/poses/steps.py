"""Small rigid-motion helpers shared by the estimators."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def rotation_deg(t: F64) -> float:
    c = (float(np.trace(t[:3, :3])) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def translation_m(t: F64) -> float:
    return float(np.linalg.norm(t[:3, 3]))


def is_rigid(t: F64) -> bool:
    return bool(np.all(np.isfinite(t))) and abs(float(np.linalg.det(t[:3, :3])) - 1.0) < 1e-3
