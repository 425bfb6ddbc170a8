"""Retrieval embeddings: L2-normalised pooled backbone features."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from tqdm import tqdm

from tasks.encoders.base import Encoder
from tasks.encoders.preprocess import Image, preprocess
from tasks.torch_runtime import cpu_has_amx
from tasks.torch_runtime import device as default_device


def embed_images(
    encoder: Encoder,
    images: list[Image],
    size: int = 224,
    batch_size: int = 64,
    device: torch.device | None = None,
    progress: bool = False,
) -> NDArray[np.float32]:
    """N x D float32, unit rows; eval-time preprocessing (short side, centre crop) at `size`."""
    target = device or default_device()
    encoder = encoder.to(target).eval()
    encoder.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    out = np.empty((len(images), encoder.feature_dim), dtype=np.float32)
    starts = range(0, len(images), batch_size)
    # float16 on CUDA; bfloat16 on a CPU with AMX tiles, where Lite0 ran 1.6x faster
    fast = target.type == "cuda" or (target.type == "cpu" and cpu_has_amx())
    with torch.inference_mode(), torch.autocast(target.type, enabled=fast):
        for start in tqdm(starts, desc="embed", disable=not progress):
            batch = preprocess(images[start : start + batch_size], size, train=False)
            batch = batch.to(target).contiguous(memory_format=torch.channels_last)
            feats = F.normalize(encoder(batch).float(), dim=1)
            out[start : start + len(batch)] = feats.cpu().numpy()
    return out


#: Centre squares a photo is embedded at, as fractions of its short side (1.0: the whole photo).
PHOTO_SCALES = (2**-0.5, 0.5, 2**-1.5)


def centre_square(image: Image, fraction: float) -> Image:
    """The centred square whose side is `fraction` of the image's short side."""
    h, w = image.shape[:2]
    side = max(1, round(min(h, w) * fraction))
    top, left = (h - side) // 2, (w - side) // 2
    return np.ascontiguousarray(image[top : top + side, left : left + side])


def photo_view(photo: Image, fraction: float) -> Image:
    """The whole photo at 1.0, else its centre square of that fraction of the short side."""
    return photo if fraction == 1.0 else centre_square(photo, fraction)


#: A photo whose whole frame matches its best crop by more than this (cosine) above its centre
#: squares is taken for a close-up and embedded whole. Measured on the demo worlds (seeds 0, 1;
#: CrossIA and pretrained): query photos, which show the room around their object, beat it by
#: at most 0.21 and by 0.12 in 99 of 100; crops used as photos beat it by 0.20-0.32 (median).
CLOSE_UP_MARGIN = 0.15


def embed_photos(
    encoder: Encoder,
    photos: list[Image],
    size: int = 224,
    scales: tuple[float, ...] = PHOTO_SCALES,
    crops: NDArray[np.float32] | None = None,
    close_up_margin: float = CLOSE_UP_MARGIN,
    device: torch.device | None = None,
    progress: bool = False,
) -> NDArray[np.float32]:
    """Unit rows: the normalised mean of a photo's embeddings at centre squares of `scales`,
    or, given the embeddings of the crops it will be matched against, its whole-frame embedding
    when that is a close-up (see choose_close_ups; not when `scales` holds the whole photo).

    A phone photo frames its object in the middle with the room around it, where a robot crop
    is a tight box. Framed as people do (the demo world's photographer: 1.7 object sizes away,
    at least 40 cm, 67 degrees across the long side) an object of 10 cm or more spans a quarter
    to 0.6 of the short side, which the default squares (1/sqrt(2) apart, as in CNN image
    retrieval's multi-scale sets) bracket; the whole photo, mostly room, is left out unless the
    object fills it."""
    total = np.zeros((len(photos), encoder.feature_dim), dtype=np.float32)
    for fraction in scales:
        views = [photo_view(p, fraction) for p in photos]
        total += embed_images(encoder, views, size=size, device=device, progress=progress)
    norms = np.linalg.norm(total, axis=1, keepdims=True)
    centre = np.asarray(total / np.maximum(norms, 1e-12), dtype=np.float32)
    if crops is None or len(crops) == 0 or len(photos) == 0 or 1.0 in scales:
        return centre
    whole = embed_images(encoder, photos, size=size, device=device, progress=progress)
    return choose_close_ups(whole, centre, crops, close_up_margin)


def choose_close_ups(
    whole: NDArray[np.float32],
    centre: NDArray[np.float32],
    crops: NDArray[np.float32],
    margin: float = CLOSE_UP_MARGIN,
) -> NDArray[np.float32]:
    """Per photo, the whole-frame row where its best crop similarity beats the centre row's by
    more than `margin` (the object fills the photo), else the centre row."""
    close = _best_similarity(whole, crops) > _best_similarity(centre, crops) + margin
    return np.where(close[:, None], whole, centre).astype(np.float32)


def _best_similarity(rows: NDArray[np.float32], crops: NDArray[np.float32]) -> NDArray[np.float32]:
    """Each row's highest dot product with a crop, a block of rows at a time (bounded memory)."""
    out = np.empty(len(rows), dtype=np.float32)
    for start in range(0, len(rows), 256):
        out[start : start + 256] = (rows[start : start + 256] @ crops.T).max(axis=1)
    return out
