"""Photo framing: whether a photo is a close-up, judged by one fixed reference encoder.

A phone photo shows its object in the middle with the room around it and is embedded by its
centre squares (embed.PHOTO_SCALES); a photo the object fills (a close-up, e.g. a crop's own
image) is embedded whole. Which of the two a photo is does not depend on the model that embeds
it, so it is decided once, with the pretrained encoder, and every model embeds the same views of
the same photo. A fine-tuned encoder's similarities are not on the pretrained one's scale: with
the demo's CrossIA model (seed 0, 12 epochs) as the judge, 13 of the 640 query photos cleared
the margin below, 12 of them one cup's whose whole frame best matched the bottle beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tasks.encoders.base import Encoder
from tasks.encoders.build import build_encoder
from tasks.encoders.embed import PHOTO_SCALES, embed_images, embed_photos, photo_chunks
from tasks.encoders.preprocess import Image
from tasks.encoders.versions import PRETRAINED_SIZE

F32 = NDArray[np.float32]

#: A photo whose whole frame matches its best crop by more than this (cosine, pretrained
#: encoder) above its centre squares is a close-up. Measured on the demo worlds (seeds 0, 1):
#: query photos beat their centre squares by at most 0.096 / 0.098 (99th percentile 0.065 /
#: 0.068); 90 % of 300 crops used as photos clear it (6 % would clear 0.25).
CLOSE_UP_MARGIN = 0.15


@dataclass(frozen=True)
class PhotoFraming:
    """Per photo: whether it is a close-up, the best crop similarity of its whole frame and of
    its centre squares, and the reference encoder's embedding at the chosen view."""

    close_up: NDArray[np.bool_]
    whole_score: F32
    centre_score: F32
    vectors: F32


def reference_encoder() -> Encoder:
    """The judge of framing: the pretrained EfficientNet-Lite0, embedding at PRETRAINED_SIZE."""
    return build_encoder("efficientnet_lite0")


def frame_photos(
    photos: Sequence[Image],
    crops: F32,
    encoder: Encoder | None = None,
    size: int = PRETRAINED_SIZE,
    margin: float = CLOSE_UP_MARGIN,
    progress: bool = False,
) -> PhotoFraming:
    """Judge each photo against `crops`, the embeddings by the same encoder (default: the
    reference) of the crops the photos will be matched against."""
    model = encoder or reference_encoder()
    centre = np.empty((len(photos), model.feature_dim), dtype=np.float32)
    whole = np.empty_like(centre)
    for rows, chunk in photo_chunks(photos, "frame photos", progress):
        centre[rows] = embed_photos(model, chunk, size=size, scales=PHOTO_SCALES)
        whole[rows] = embed_images(model, chunk, size=size)
    whole_score, centre_score = best_similarity(whole, crops), best_similarity(centre, crops)
    close = whole_score > centre_score + margin
    vectors = np.where(close[:, None], whole, centre).astype(np.float32)
    return PhotoFraming(close, whole_score, centre_score, vectors)


def best_similarity(rows: F32, crops: F32) -> F32:
    """Each row's highest dot product with a crop (-1 without crops), a block of rows at a
    time (bounded memory)."""
    out = np.full(len(rows), -1.0, dtype=np.float32)
    if len(crops) == 0:
        return out
    for start in range(0, len(rows), 256):
        out[start : start + 256] = (rows[start : start + 256] @ crops.T).max(axis=1)
    return out
