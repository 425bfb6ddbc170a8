"""Label images stored as 16-bit PNG."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

_MAX_LABEL = np.iinfo(np.uint16).max


def labels_to_png(labels: NDArray[np.integer]) -> bytes:
    if labels.ndim != 2:
        raise ValueError(f"labels must be 2-D, got shape {labels.shape}")
    if labels.size and (labels.min() < 0 or labels.max() > _MAX_LABEL):
        raise ValueError(f"labels must lie in 0..{_MAX_LABEL} to fit a 16-bit PNG")
    ok, encoded = cv2.imencode(".png", labels.astype(np.uint16))
    if not ok:
        raise ValueError("PNG encoding failed")
    return encoded.tobytes()


def png_to_labels(data: bytes) -> NDArray[np.int32]:
    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if decoded is None or decoded.ndim != 2:
        raise ValueError("not a single-channel label PNG")
    return decoded.astype(np.int32)
