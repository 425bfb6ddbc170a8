"""Retrieval embeddings: L2-normalised pooled backbone features."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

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
    images: Sequence[Image],
    size: int = 224,
    batch_size: int = 64,
    device: torch.device | None = None,
    progress: bool = False,
) -> NDArray[np.float32]:
    """N x D float32, unit rows; eval-time preprocessing (short side, centre crop) at `size`.
    ``images`` is read one batch at a time (``images[i:j]``), so a DecodedImages decodes only
    that batch."""
    target = device or default_device()
    encoder = encoder.to(target).eval()
    encoder.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    out = np.empty((len(images), encoder.feature_dim), dtype=np.float32)
    starts = range(0, len(images), batch_size)
    # float16 on CUDA; bfloat16 on a CPU with AMX tiles, where Lite0 ran 1.6x faster
    fast = target.type == "cuda" or (target.type == "cpu" and cpu_has_amx())
    with torch.inference_mode(), torch.autocast(target.type, enabled=fast):
        for start in tqdm(starts, desc="embed", disable=not progress):
            batch = preprocess(list(images[start : start + batch_size]), size, train=False)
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


#: Photos decoded and embedded together: one batch of embed_images per view (its batch size, so
#: the batches are those of embedding every photo's view at once).
PHOTO_CHUNK = 64


def photo_chunks(
    photos: Sequence[Image], desc: str, progress: bool
) -> Iterator[tuple[slice, list[Image]]]:
    """The photos PHOTO_CHUNK at a time, each read once, with where they go in the output."""
    with tqdm(total=len(photos), desc=desc, unit="photo", disable=not progress) as bar:
        for start in range(0, len(photos), PHOTO_CHUNK):
            chunk = list(photos[start : start + PHOTO_CHUNK])
            yield slice(start, start + len(chunk)), chunk
            bar.update(len(chunk))


def embed_photos(
    encoder: Encoder,
    photos: Sequence[Image],
    size: int = 224,
    scales: tuple[float, ...] = PHOTO_SCALES,
    close_up: NDArray[np.bool_] | None = None,
    device: torch.device | None = None,
    progress: bool = False,
) -> NDArray[np.float32]:
    """Unit rows: the normalised mean of a photo's embeddings at centre squares of `scales`,
    or its whole-frame embedding where `close_up` marks it (see framing.frame_photos).

    A phone photo frames its object in the middle with the room around it, where a robot crop
    is a tight box. Framed as people do (the demo world's photographer: 1.7 object sizes away,
    at least 40 cm, 67 degrees across the long side) an object of 10 cm or more spans a quarter
    to 0.6 of the short side, which the default squares (1/sqrt(2) apart, as in CNN image
    retrieval's multi-scale sets) bracket; the whole photo, mostly room, is left out unless the
    object fills it. Photos are read PHOTO_CHUNK at a time (see embed_images)."""
    if close_up is not None and len(close_up) != len(photos):
        raise ValueError(f"close_up marks {len(close_up)} photos, not {len(photos)}")
    out = np.empty((len(photos), encoder.feature_dim), dtype=np.float32)
    for rows, chunk in photo_chunks(photos, "embed photos", progress):
        marks = None if close_up is None else close_up[rows]
        out[rows] = _embed_chunk(encoder, chunk, size, scales, marks, device)
    return out


def _embed_chunk(
    encoder: Encoder,
    photos: list[Image],
    size: int,
    scales: tuple[float, ...],
    close_up: NDArray[np.bool_] | None,
    device: torch.device | None,
) -> NDArray[np.float32]:
    total = np.zeros((len(photos), encoder.feature_dim), dtype=np.float32)
    for fraction in scales:
        views = [photo_view(p, fraction) for p in photos]
        total += embed_images(encoder, views, size=size, device=device)
    vecs = np.asarray(total / np.maximum(np.linalg.norm(total, axis=1, keepdims=True), 1e-12),
                      dtype=np.float32)
    idx = np.flatnonzero(close_up) if close_up is not None else np.empty(0, np.int64)
    if idx.size:
        vecs[idx] = embed_images(encoder, [photos[i] for i in idx], size=size, device=device)
    return vecs
